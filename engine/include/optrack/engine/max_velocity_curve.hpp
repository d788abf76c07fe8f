#pragma once
// The maximum-velocity curve (MVC) of a problem: at each s the largest x = ṡ² for which some
// s̈ meets every limit row at s (docs/method.md §2.2), the curve a time-optimal profile touches
// where a limit is active. The same projection the reachability passes bound x with.
#include <vector>

#include "optrack/engine/problem.hpp"

namespace optrack::engine {

/// MVC x_max(s) [1/s²] at each of `s` (values in [0, 1]): 0 where no speed is admissible,
/// +inf where no row bounds x. A torque row with viscous friction (d √x) is linearised at the
/// curve itself, by a few fixed-point passes from d = 0.
std::vector<double> max_velocity_curve(const Problem& problem, const std::vector<double>& s);

}  // namespace optrack::engine
