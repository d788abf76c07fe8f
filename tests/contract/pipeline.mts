// The paper's three steps through a client generated from api/openapi.yaml (openapi-typescript
// types + openapi-fetch), against a real optrackd: identify a path on the simulated IRB140,
// optimise it, track it, read the log. Compiled with strict tsc and no type assertions: every
// value is typed by the document, and a job's summary is narrowed by its `kind`.
//   node dist/pipeline.mjs BUILD/bin/optrackd
import { spawn } from "node:child_process";
import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { createInterface } from "node:readline";
import createClient from "openapi-fetch";
import type { components, paths } from "./generated/optrack.js";

type Job = components["schemas"]["Job"];
type Client = ReturnType<typeof createClient<paths, "application/json">>;

function fail(what: string, detail: unknown): never {
  throw new Error(`${what}: ${JSON.stringify(detail)}`);
}

/** Long-polls the job until it is done (the server caps one wait at 30 s). */
async function finished(client: Client, id: string): Promise<Job> {
  for (let round = 0; round < 10; ++round) {
    const { data, error } = await client.GET("/v1/jobs/{id}", { params: { path: { id }, query: { wait: 30 } } });
    if (error !== undefined) fail(`GET /v1/jobs/${id}`, error);
    if (data.done) return data;
  }
  fail(`job ${id}`, "not done after 300 s");
}

async function pipeline(client: Client): Promise<void> {
  // 1. Identification along the paper's bar.
  const ident = await client.POST("/v1/identifications", {
    body: { bar: "preset:paper", force_N: 10, speed_m_s: 0.02, seed: 1 },
  });
  if (ident.error !== undefined) fail("POST /v1/identifications", ident.error);
  const identified = await finished(client, ident.data.id);
  if (identified.kind !== "identification" || identified.state !== "succeeded") fail("identification", identified);
  const pathId = identified.summary?.path_id;
  if (pathId === undefined) fail("identification without a path", identified.summary);
  const rms = identified.summary?.figures.rms_deviation_m ?? Number.NaN;
  if (!(rms < 1e-3)) fail("identified path's rms deviation", rms);

  // 2. Optimisation of the identified path with derivative weighting.
  const opt = await client.POST("/v1/optimisations", {
    body: { path_id: pathId, options: { derivative_weight: 1e-8 } },
  });
  if (opt.error !== undefined) fail("POST /v1/optimisations", opt.error);
  const optimised = await finished(client, opt.data.id);
  if (optimised.kind !== "optimisation" || optimised.summary?.status !== "optimal") fail("optimisation", optimised);
  const planned = optimised.summary.traverse_time_s ?? Number.NaN;
  if (!(planned > 0)) fail("planned traverse time", planned);
  if (optimised.links.cancel !== undefined) fail("a finished job advertises cancel", optimised.links);

  // 3. Tracking with Path Velocity Control, faster than real time.
  const track = await client.POST("/v1/tracking-sessions", {
    body: { optimisation_id: optimised.id, pace: "fast" },
  });
  if (track.error !== undefined) fail("POST /v1/tracking-sessions", track.error);
  const tracked = await finished(client, track.data.id);
  if (tracked.kind !== "tracking" || tracked.state !== "succeeded") fail("tracking", tracked);
  if (tracked.summary?.reached_end !== true) fail("tracking did not reach the end", tracked.summary);
  const session = await client.GET("/v1/tracking-sessions/{id}", { params: { path: { id: tracked.id } } });
  if (session.error !== undefined) fail("GET /v1/tracking-sessions/{id}", session.error);
  const traverse = session.data.figures?.traverse_time_s ?? Number.NaN;
  if (!(traverse >= planned * 0.99 && traverse < planned * 1.2)) fail("tracked vs planned time", { traverse, planned });

  // 4. The log: JSON typed by the document, and the CSV from its own route.
  const log = await client.GET("/v1/tracking-sessions/{id}/log", { params: { path: { id: tracked.id } } });
  if (log.error !== undefined) fail("GET /v1/tracking-sessions/{id}/log", log.error);
  const periods = log.data.t.length;
  if (periods < 10 || log.data.q.length !== periods || log.data.q[0]?.length !== 6) fail("log shape", periods);
  const csv = await client.GET("/v1/tracking-sessions/{id}/log.csv", {
    params: { path: { id: tracked.id } },
    parseAs: "text",
  });
  if (csv.error !== undefined) fail("GET /v1/tracking-sessions/{id}/log.csv", csv.error);
  const rows = csv.data.trim().split("\n").length - 1;
  if (rows !== periods) fail("CSV rows vs JSON periods", { rows, periods });
  console.log(
    `pipeline: identified ${pathId} (rms ${rms.toExponential(2)} m), planned ${planned.toFixed(4)} s, ` +
      `tracked ${traverse.toFixed(4)} s, ${periods} log periods`,
  );
}

async function main(): Promise<void> {
  const optrackd = process.argv[2];
  if (optrackd === undefined) fail("usage", "pipeline.mjs OPTRACKD");
  const dir = mkdtempSync(join(tmpdir(), "optrack-client-"));
  const server = spawn(optrackd, ["--port", "0", "--db", join(dir, "optrack.db")], {
    stdio: ["ignore", "pipe", "inherit"],
  });
  try {
    const lines = createInterface({ input: server.stdout });
    let base = "";
    for await (const line of lines) {
      const at = line.indexOf("listening on ");
      if (at >= 0) {
        base = line.slice(at + "listening on ".length).trim();
        break;
      }
    }
    if (base === "") fail("optrackd", "did not start");
    const client = createClient<paths, "application/json">({ baseUrl: base });
    for (let tries = 0; ; ++tries) {
      const ready = await client.GET("/readyz");
      if (ready.data?.status === "ready") break;
      if (tries > 200) fail("optrackd", "not ready");
    }
    await pipeline(client);
    console.log("1 passed, 0 failed");
  } finally {
    server.kill("SIGTERM");
    rmSync(dir, { recursive: true, force: true });
  }
}

main().catch((e: unknown) => {
  console.error(e instanceof Error ? e.message : e);
  console.log("0 passed, 1 failed");
  process.exit(1);
});
