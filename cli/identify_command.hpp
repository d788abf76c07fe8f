#pragma once
// `optrack identify`: contact-force path identification on the simulated IRB140 (issue 5,
// METHODS.md §1).

namespace optrack::cli {

/// optrack identify [--bar FILE|preset:NAME] [--force-N F] [--vertical-force-N F]
///                  [--speed-m-s V] [--seed K] [--name NAME] [--out PATH.json]
///                  [--report REPORT.json]
/// Prints one JSON object: status, message (if any) and the figures (rms_deviation_m,
/// max_deviation_m, force_within_10pct_fraction, orientation_max_error_rad, coverage,
/// realtime_factor, samples, ...). --out writes the identified path as a path body
/// {"name", "q", "t", "source"} (POST /v1/paths, `optrack optimise --problem`); --report
/// writes everything including the 250 Hz samples. Exit 0 completed, 2 bad input, 3 the
/// identification did not complete.
int run_identify(int argc, char** argv);

}  // namespace optrack::cli
