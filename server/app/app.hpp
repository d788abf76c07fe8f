#pragma once
// Composition root: opens and migrates the database, builds the job runners and the queue,
// serves HTTP until SIGTERM/SIGINT, then drains.
#include <memory>
#include <string>

#include "config.hpp"

namespace optrack::server::app {

/// Runs optrackd with `config` until a termination signal. Returns the process exit code.
/// `executable_dir` locates the optrack-solver binary when config.solver is empty.
int run_server(const Config& config, const std::string& executable_dir);

}  // namespace optrack::server::app
