#pragma once
// POST /v1/identifications bodies and identification results <-> JSON.
#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <vector>

#include "optrack/api/validation.hpp"
#include "optrack/sim/bar.hpp"
#include "optrack/sim/identification_run.hpp"

namespace optrack::api {

/// The largest sensor-noise seed taken (the API and the command line, docs/formats.md §5.2).
inline constexpr std::uint64_t kMaxSeed = 2000000000;

/// A bar: "preset:NAME" or {"centerline_m": [[x,y,z],...], "radius_m", "friction",
/// "approach": {"start_m", "search_direction", "slide_direction"}} (docs/formats.md §5.1).
/// Throws ValidationError.
sim::BarSpec parse_bar_json(const nlohmann::json& j, const std::string& pointer = "/bar");

/// {"bar", "force_N", "vertical_force_N", "speed_m_s", "seed", "name"} (docs/formats.md §5.2);
/// defaults are the run's (10 N, 5 N, 0.02 m/s, seed 1, preset:paper). Throws ValidationError.
sim::IdentificationRunOptions parse_identification_request(const nlohmann::json& j);

/// Figures against the simulated bar (docs/formats.md §5.3: rms_deviation_m, max_deviation_m,
/// force_within_10pct_fraction, orientation_max_error_rad, coverage, realtime_factor, ...).
nlohmann::json identification_figures_json(const sim::IdentificationFigures& f);
/// Most points of slide_samples_json.
inline constexpr std::size_t kSlideSamplePoints = 300;
/// A decimated copy of the slide for plots (docs/formats.md §5.3, `slide_samples`): at most
/// `max_points` samples evenly spaced in time (the first and last kept), as
/// {"t_s": [...], "tcp_xy_m": [[x, y], ...], "force_xy_N": [[fx, fy], ...]}: the measured TCP
/// position and the measured (compensated) sensor force in the horizontal plane, base frame;
/// rounded to 1 µm, 1 mN and 1 ms.
nlohmann::json slide_samples_json(const std::vector<sim::IdentificationSample>& samples,
                                  std::size_t max_points = kSlideSamplePoints);
/// The identified path as a path body {"name", "q", "t", "source"}.
nlohmann::json identified_path_json(const sim::IdentifiedPath& p);

}  // namespace optrack::api
