-- optrack schema v2: an optimisation's profile is stored as compact bytes next to the rest of
-- its result (api/profile_blob.hpp); result_json then holds the result without
-- solution.profile. Rows written before (profile NULL) keep the profile in result_json.
ALTER TABLE job_results ADD COLUMN profile BLOB;
