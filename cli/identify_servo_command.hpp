#pragma once
// `optrack identify-servo`: step and chirp experiments on the simulated IRB140 in
// velocity-reference mode and the fit of u = M q̈ + D q̇ per joint (docs/velocity-reference.md).
// Its options, output and exit codes: identify_servo_spec() (= --help).
#include "cli_common.hpp"

namespace optrack::cli {

/// The command's synopsis and options (its --help text and the options it accepts).
const CliCommand& identify_servo_spec();

int run_identify_servo(int argc, char** argv);

}  // namespace optrack::cli
