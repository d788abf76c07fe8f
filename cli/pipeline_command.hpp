#pragma once
// `optrack pipeline`: the paper end to end on the simulated cell: identification of the bar
// (sim::run_identification) -> pure and derivative-weighted time-optimal plans of the
// identified path for the IRB140 -> PVC tracking of the weighted plan, with a table next to
// the paper's numbers. Its options, output and exit codes: pipeline_spec() (= --help).
#include "cli_common.hpp"

namespace optrack::cli {

/// The command's synopsis and options (its --help text and the options it accepts).
const CliCommand& pipeline_spec();

int run_pipeline(int argc, char** argv);

}  // namespace optrack::cli
