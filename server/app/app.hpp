#pragma once
// Composition root: opens and migrates the database, builds the job runners and the queue,
// serves HTTP until SIGTERM/SIGINT, then drains.
#include <memory>
#include <string>

#include "config.hpp"

namespace optrack::server::app {

/// Sets up the log (level, format, the API token as a secret) from `config`.
void configure_log(const Config& config);

/// Runs optrackd with `config` until a termination signal. Returns the process exit code.
/// `executable_dir` locates the optrack-solver binary when config.solver is empty.
int run_server(const Config& config, const std::string& executable_dir);

}  // namespace optrack::server::app
