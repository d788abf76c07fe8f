#pragma once
// `optrack identify`: contact-force path identification on the simulated IRB140 (paper §3,
// docs/method.md). Its options, output and exit codes: identify_spec() (= --help).
#include "cli_common.hpp"

namespace optrack::cli {

/// The command's synopsis and options (its --help text and the options it accepts).
const CliCommand& identify_spec();

int run_identify(int argc, char** argv);

}  // namespace optrack::cli
