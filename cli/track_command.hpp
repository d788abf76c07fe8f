#pragma once
// `optrack track`: PVC tracking of an optimised plan on the simulated IRB140 (paper §5,
// docs/tracking.md). Its options, output and exit codes: track_spec() (= --help).
#include "cli_common.hpp"

namespace optrack::cli {

/// The command's synopsis and options (its --help text and the options it accepts).
const CliCommand& track_spec();

int run_track(int argc, char** argv);

}  // namespace optrack::cli
