-- optrack schema v1 for PostgreSQL: the same tables, columns and constraints as
-- migrations/0001_init.sql (SQLite), in PostgreSQL's types: times are BIGINT UTC
-- milliseconds, counters INTEGER, payloads TEXT (JSON text as the API hands it over).

CREATE TABLE paths (
  id            TEXT PRIMARY KEY,
  name          TEXT NOT NULL,
  source        TEXT NOT NULL,
  dof           INTEGER NOT NULL,
  sample_count  INTEGER NOT NULL,
  etag          TEXT NOT NULL,
  created_ms    BIGINT NOT NULL
);

CREATE TABLE path_samples (
  path_id       TEXT PRIMARY KEY REFERENCES paths(id) ON DELETE CASCADE,
  samples_json  TEXT NOT NULL
);

CREATE TABLE jobs (
  id                TEXT PRIMARY KEY,
  seq               BIGINT NOT NULL UNIQUE,       -- claim order and pagination cursor
  kind              TEXT NOT NULL,
  state             TEXT NOT NULL DEFAULT 'queued'
                    CHECK (state IN ('queued','running','canceling','succeeded','failed','canceled')),
  attempt           INTEGER NOT NULL DEFAULT 0,   -- fencing token
  max_attempts      INTEGER NOT NULL DEFAULT 3,
  run_after_ms      BIGINT NOT NULL,
  lease_owner       TEXT,
  lease_expires_ms  BIGINT,
  cancel_requested  INTEGER NOT NULL DEFAULT 0,
  path_id           TEXT REFERENCES paths(id),
  request_json      TEXT NOT NULL,
  progress_json     TEXT,
  summary_json      TEXT,
  error_json        TEXT,
  created_ms        BIGINT NOT NULL,
  started_ms        BIGINT,
  finished_ms       BIGINT,
  updated_ms        BIGINT NOT NULL
);
-- seq numbers of the creates of every node (SQLite: max(seq) + 1 under its one writer).
CREATE SEQUENCE jobs_seq OWNED BY jobs.seq;
CREATE INDEX jobs_claim ON jobs(state, run_after_ms, seq);
CREATE INDEX jobs_kind ON jobs(kind, seq);
CREATE INDEX jobs_path ON jobs(path_id);
-- The leases a node heartbeats and the rescuer scans.
CREATE INDEX jobs_lease ON jobs(lease_owner) WHERE lease_owner IS NOT NULL;

CREATE TABLE job_results (
  job_id        TEXT PRIMARY KEY REFERENCES jobs(id) ON DELETE CASCADE,
  attempt       INTEGER NOT NULL,
  result_json   TEXT NOT NULL,
  created_ms    BIGINT NOT NULL
);

CREATE TABLE idempotency_keys (
  client        TEXT NOT NULL,
  key           TEXT NOT NULL,
  body_sha256   TEXT NOT NULL,
  state         TEXT NOT NULL CHECK (state IN ('in_flight','done')),
  status        INTEGER,
  headers_json  TEXT,
  response      TEXT,
  expires_ms    BIGINT NOT NULL,
  PRIMARY KEY (client, key)
);
