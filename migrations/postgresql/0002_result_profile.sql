-- optrack schema v2 for PostgreSQL (migrations/0002_result_profile.sql): an optimisation's
-- profile as compact bytes next to the rest of its result.
ALTER TABLE job_results ADD COLUMN profile BYTEA;
