#pragma once
// `optrack track` (PVC tracking of an optimised plan on the simulated IRB140, issue 6) and
// the pieces `optrack pipeline` reuses.
#include <nlohmann/json.hpp>
#include <string>

#include "optrack/engine/tracking.hpp"
#include "optrack/sim/tracking_run.hpp"

namespace optrack::cli {

/// optrack track --plan RESULT.json [--payload-kg M] [--inertia-error F] [--friction-error F]
///               [--alpha A] [--period-s H] [--reserve R] [--log LOG.csv]
/// Prints one JSON object (api::tracking_figures_json). Exit 0 reached the end, 2 bad input,
/// 3 the run did not reach the end.
int run_track(int argc, char** argv);

}  // namespace optrack::cli
