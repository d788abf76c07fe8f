-- optrack schema v1: stored paths, durable jobs, job results, idempotency keys.
-- Times are integer UTC milliseconds. Large payloads (path samples, job results) live in
-- their own tables so that the queue's scans of job rows (claim, heartbeat, rescue) stay small.

CREATE TABLE paths (
  id            TEXT PRIMARY KEY,
  name          TEXT NOT NULL,
  source        TEXT NOT NULL,
  dof           INTEGER NOT NULL,
  sample_count  INTEGER NOT NULL,
  etag          TEXT NOT NULL,
  created_ms    INTEGER NOT NULL
);

CREATE TABLE path_samples (
  path_id       TEXT PRIMARY KEY REFERENCES paths(id) ON DELETE CASCADE,
  samples_json  TEXT NOT NULL
);

CREATE TABLE jobs (
  id                TEXT PRIMARY KEY,
  seq               INTEGER NOT NULL UNIQUE,      -- claim order and pagination cursor
  kind              TEXT NOT NULL,
  state             TEXT NOT NULL DEFAULT 'queued'
                    CHECK (state IN ('queued','running','canceling','succeeded','failed','canceled')),
  attempt           INTEGER NOT NULL DEFAULT 0,   -- fencing token
  max_attempts      INTEGER NOT NULL DEFAULT 3,
  run_after_ms      INTEGER NOT NULL,
  lease_owner       TEXT,
  lease_expires_ms  INTEGER,
  cancel_requested  INTEGER NOT NULL DEFAULT 0,
  path_id           TEXT REFERENCES paths(id),
  request_json      TEXT NOT NULL,
  progress_json     TEXT,
  summary_json      TEXT,
  error_json        TEXT,
  created_ms        INTEGER NOT NULL,
  started_ms        INTEGER,
  finished_ms       INTEGER,
  updated_ms        INTEGER NOT NULL
);
CREATE INDEX jobs_claim ON jobs(state, run_after_ms, seq);
CREATE INDEX jobs_kind ON jobs(kind, seq);
CREATE INDEX jobs_path ON jobs(path_id);

CREATE TABLE job_results (
  job_id        TEXT PRIMARY KEY REFERENCES jobs(id) ON DELETE CASCADE,
  attempt       INTEGER NOT NULL,
  result_json   TEXT NOT NULL,
  created_ms    INTEGER NOT NULL
);

CREATE TABLE idempotency_keys (
  client        TEXT NOT NULL,
  key           TEXT NOT NULL,
  body_sha256   TEXT NOT NULL,
  state         TEXT NOT NULL CHECK (state IN ('in_flight','done')),
  status        INTEGER,
  headers_json  TEXT,
  response      TEXT,
  expires_ms    INTEGER NOT NULL,
  PRIMARY KEY (client, key)
);
