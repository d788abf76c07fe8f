#include "optrack/api/identification_json.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

#include "json_util.hpp"

namespace optrack::api {

namespace {

std::optional<Eigen::Vector3d> vec3(const nlohmann::json& j, const char* key, const std::string& base,
                                    std::vector<FieldError>& errors, bool required) {
  const auto v = internal::optional_vector(j, key, base, errors, 3);
  if (v.empty()) {
    if (required && (!j.contains(key) || j[key].is_null())) errors.push_back({base + "/" + key, "is required"});
    return std::nullopt;
  }
  if (v.size() != 3) {
    errors.push_back({base + "/" + key, "must be [x, y, z]"});
    return std::nullopt;
  }
  return Eigen::Vector3d(v[0], v[1], v[2]);
}

}  // namespace

sim::BarSpec parse_bar_json(const nlohmann::json& j, const std::string& ptr) {
  if (j.is_string()) {
    const std::string s = j.get<std::string>();
    const std::string prefix = "preset:";
    const std::string name = s.rfind(prefix, 0) == 0 ? s.substr(prefix.size()) : s;
    try {
      return sim::preset_bar(name);
    } catch (const std::invalid_argument& e) {
      throw ValidationError(std::vector<FieldError>{{ptr, e.what()}});
    }
  }
  if (!j.is_object()) throw ValidationError(std::vector<FieldError>{{ptr, "must be \"preset:NAME\" or a bar object"}});
  std::vector<FieldError> errors;
  // Strict (docs/api.md, "Strict objects"): the bar is where the robot presses and slides.
  internal::check_known_members(j, {"name", "centerline_m", "radius_m", "friction", "approach"}, ptr, errors);
  sim::BarSpec bar;
  bar.name = internal::optional_string(j, "name", ptr, errors).value_or("bar");
  const Eigen::MatrixXd c = internal::required_matrix(j, "centerline_m", ptr, errors, 10000, 3);
  if (errors.empty() && (c.cols() != 3 || c.rows() < 2)) {
    errors.push_back({ptr + "/centerline_m", "needs at least 2 points [x, y, z]"});
  }
  if (errors.empty()) {
    for (Eigen::Index r = 0; r < c.rows(); ++r) bar.centerline_m.emplace_back(c(r, 0), c(r, 1), c(r, 2));
  }
  if (auto r = internal::optional_number(j, "radius_m", ptr, errors)) {
    if (!(*r > 0 && *r < 0.2)) errors.push_back({ptr + "/radius_m", "must be in (0, 0.2) m"});
    bar.radius_m = *r;
  }
  if (auto f = internal::optional_number(j, "friction", ptr, errors)) {
    if (!(*f >= 0 && *f <= 2)) errors.push_back({ptr + "/friction", "must be in [0, 2]"});
    bar.friction = *f;
  }
  if (j.contains("approach") && !j["approach"].is_null()) {
    const auto& a = j["approach"];
    const std::string aptr = ptr + "/approach";
    if (!a.is_object()) {
      errors.push_back({aptr, "must be an object"});
    } else {
      internal::check_known_members(a, {"start_m", "search_direction", "slide_direction"}, aptr, errors);
      sim::BarApproach ap;
      auto start = vec3(a, "start_m", aptr, errors, true);
      auto dir = vec3(a, "search_direction", aptr, errors, true);
      auto slide = vec3(a, "slide_direction", aptr, errors, false);
      if (dir && dir->norm() < 1e-9) errors.push_back({aptr + "/search_direction", "must not be zero"});
      if (start && dir) {
        ap.start_m = *start;
        ap.search_direction = dir->normalized();
        if (slide) ap.slide_direction = *slide;
        bar.approach = ap;
      }
    }
  }
  if (!errors.empty()) throw ValidationError(std::move(errors));
  std::optional<sim::BarGeometry> geometry;
  try {
    geometry.emplace(bar);  // the simulation's own validation (coincident points, ...)
  } catch (const std::invalid_argument& e) {
    throw ValidationError(std::vector<FieldError>{{ptr, e.what()}});
  }
  try {
    // The approach must be one the run can set up (docs/formats.md §5.1): the derived one needs
    // a bar that does not start vertical (no side to approach from), a given one a search
    // direction with a horizontal part (the probe's arm is laid along it). Refused here, not
    // failed at run time.
    if (!bar.approach) {
      const sim::ProbeGeometry probe;
      (void)sim::derived_approach(*geometry, probe.stick_radius_m, probe.nominal_bar_radius_m);
    } else if (Eigen::Vector2d(bar.approach->search_direction.x(), bar.approach->search_direction.y()).norm() <
               1e-6 * bar.approach->search_direction.norm()) {
      throw ValidationError(std::vector<FieldError>{
          {ptr + "/approach/search_direction", "must not be vertical: the probe searches sideways for the bar"}});
    }
  } catch (const std::invalid_argument&) {
    throw ValidationError(std::vector<FieldError>{
        {ptr + "/centerline_m",
         "must not start vertical: the derived approach comes at the bar from its side, and a vertical bar "
         "has none the probe can slide along (docs/formats.md §5.1)"}});
  }
  return bar;
}

sim::IdentificationRunOptions parse_identification_request(const nlohmann::json& j) {
  if (!j.is_object()) throw ValidationError(std::vector<FieldError>{{"/", "must be a JSON object"}});
  std::vector<FieldError> errors;
  // Strict (docs/api.md, "Strict objects"): each member sets how the robot presses and moves
  // ("force": 50 for force_N would have run at the default 10 N).
  internal::check_known_members(j, {"bar", "force_N", "vertical_force_N", "speed_m_s", "seed", "name"}, "", errors);
  sim::IdentificationRunOptions o;
  try {
    o.bar = parse_bar_json(j.contains("bar") && !j["bar"].is_null() ? j["bar"] : nlohmann::json("preset:paper"));
  } catch (const ValidationError& e) {
    errors.insert(errors.end(), e.errors().begin(), e.errors().end());
  }
  auto positive = [&](const char* key, double lo, double hi, double& out) {
    if (auto v = internal::optional_number(j, key, "", errors)) {
      if (!(*v > lo && *v <= hi)) {
        errors.push_back({std::string("/") + key, "must be in (" + std::to_string(lo) + ", " + std::to_string(hi) + "]"});
      }
      out = *v;
    }
  };
  positive("force_N", 0.0, 100.0, o.normal_force_N);
  positive("vertical_force_N", 0.0, 100.0, o.vertical_force_N);
  if (auto v = internal::optional_number(j, "speed_m_s", "", errors)) {
    if (!(*v >= engine::kMinSlideSpeed_m_s && *v <= engine::kMaxSlideSpeed_m_s)) {
      errors.push_back({"/speed_m_s", "must be in [0.01, 0.05] m/s (slower and faster slides are refused: docs/formats.md §5.2)"});
    }
    o.speed_m_s = *v;
  }
  if (errors.empty()) {
    // The slide is horizontal (along up x n_hat) and the vertical force loop follows the bar's
    // height, its output bounded by max_correction_speed_m_s: a bar rising more steeply than
    // atan(that / speed_m_s) from the horizontal outruns it, and the probe cannot follow it
    // (docs/formats.md §5.1; outside check oc13: a bar of 83 deg slid 597 s off it). Measured on
    // the chain the simulation builds.
    const double steepest = sim::steepest_rise_rad(sim::BarGeometry(o.bar));
    const double bound = std::atan(engine::IdentificationOptions{}.max_correction_speed_m_s / o.speed_m_s);
    if (steepest > bound) {
      char msg[320];
      std::snprintf(msg, sizeof msg,
                    "rises at up to %.1f deg from the horizontal; at %.3g m/s the probe follows at most %.1f deg "
                    "(the slide is horizontal, the vertical force loop follows the height at up to %.3g m/s: "
                    "docs/formats.md §5.1)",
                    steepest * 180.0 / std::numbers::pi, o.speed_m_s, bound * 180.0 / std::numbers::pi,
                    engine::IdentificationOptions{}.max_correction_speed_m_s);
      errors.push_back({"/bar/centerline_m", msg});
    }
  }
  if (auto s = internal::optional_int(j, "seed", "", errors, 0, static_cast<int>(kMaxSeed))) o.seed = static_cast<std::uint64_t>(*s);
  if (auto n = internal::optional_string(j, "name", "", errors)) o.name = *n;
  if (!errors.empty()) throw ValidationError(std::move(errors));
  return o;
}

nlohmann::json identification_figures_json(const sim::IdentificationFigures& f) {
  // The identified path's figures exist only with a path: a run stopped (or e-stopped) on the
  // way has none, and its 0s read as a perfect path over nothing (outside check #22).
  const bool has_path = f.path_samples > 0;
  const auto of_path = [has_path](double v) { return has_path ? nlohmann::json(v) : nlohmann::json(nullptr); };
  return {{"rms_deviation_m", of_path(f.rms_deviation_m)},
          {"max_deviation_m", of_path(f.max_deviation_m)},
          {"raw_rms_deviation_m", f.raw_rms_deviation_m},
          {"raw_max_deviation_m", f.raw_max_deviation_m},
          {"vertical_rms_deviation_m", f.vertical_rms_deviation_m},
          {"force_within_10pct_fraction", f.force_within_10pct_fraction},
          {"measured_force_within_10pct_fraction", f.measured_force_within_10pct_fraction},
          {"vertical_force_within_10pct_fraction", f.vertical_force_within_10pct_fraction},
          {"normal_force_rms_error_N", f.normal_force_rms_error_N},
          {"vertical_force_rms_error_N", f.vertical_force_rms_error_N},
          {"orientation_max_error_rad", f.orientation_max_error_rad},
          {"orientation_rms_error_rad", f.orientation_rms_error_rad},
          {"coverage", of_path(f.coverage)},
          {"bar_length_m", f.bar_length_m},
          {"friction_angle_mean_rad", f.friction_angle_mean_rad},
          {"friction_angle_max_rad", f.friction_angle_max_rad},
          {"corrected_angle_mean_rad", f.corrected_angle_mean_rad},
          {"corrected_angle_max_rad", f.corrected_angle_max_rad},
          {"sim_time_s", f.sim_time_s},
          {"slide_time_s", f.slide_time_s},
          {"wall_time_s", f.wall_time_s},
          {"realtime_factor", f.realtime_factor},
          {"cpu_time_s", f.cpu_time_s},
          {"cpu_realtime_factor", f.cpu_realtime_factor},
          {"covered_from_m", of_path(f.covered_from_m)},
          {"covered_to_m", of_path(f.covered_to_m)},
          {"samples", f.samples},
          {"path_samples", f.path_samples}};
}

nlohmann::json slide_samples_json(const std::vector<sim::IdentificationSample>& samples, std::size_t max_points) {
  const auto round_to = [](double v, double unit) { return std::isfinite(v) ? std::round(v / unit) * unit : 0.0; };
  nlohmann::json t = nlohmann::json::array(), tcp = nlohmann::json::array(), force = nlohmann::json::array();
  const std::size_t n = samples.size();
  const std::size_t m = std::min(n, std::max<std::size_t>(max_points, 2));
  for (std::size_t k = 0; k < m; ++k) {
    // Evenly spaced indices, the first and the last included.
    const std::size_t i = m == 1 ? 0 : (k * (n - 1) + (m - 1) / 2) / (m - 1);
    const auto& s = samples[i];
    t.push_back(round_to(s.t_s, 1e-3));
    tcp.push_back({round_to(s.tcp_m.x(), 1e-6), round_to(s.tcp_m.y(), 1e-6)});
    force.push_back({round_to(s.measured_force_N.x(), 1e-3), round_to(s.measured_force_N.y(), 1e-3)});
  }
  return {{"t_s", t}, {"tcp_xy_m", tcp}, {"force_xy_N", force}};
}

nlohmann::json identified_path_json(const sim::IdentifiedPath& p) {
  nlohmann::json q = nlohmann::json::array();
  for (Eigen::Index r = 0; r < p.q.rows(); ++r) {
    nlohmann::json row = nlohmann::json::array();
    for (Eigen::Index c = 0; c < p.q.cols(); ++c) row.push_back(p.q(r, c));
    q.push_back(std::move(row));
  }
  return {{"name", p.name}, {"source", p.source}, {"t", p.t}, {"q", q}};
}

}  // namespace optrack::api
