// The figure builders (plot/figures.hpp) on small solved problems and a synthetic log: each
// figure is well-formed, has its axis labels with units, its legend and its limit lines.
#include "optrack/plot/figures.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "../common/xml_check.hpp"
#include "optrack/api/problem_json.hpp"
#include "optrack/api/solve_request.hpp"
#include "optrack/engine/max_velocity_curve.hpp"

namespace optrack::plot {
namespace {

using optrack::testing::parses_as_xml;

bool has(const std::string& svg, const std::string& text) { return svg.find(text) != std::string::npos; }

// The IRB140 along a short joint-space path, its own limits (velocity and torque).
nlohmann::json irb140_problem() {
  nlohmann::json q = nlohmann::json::array();
  for (int k = 0; k < 6; ++k) {
    const double a = 0.1 * k;
    q.push_back({a, -0.3 + 0.5 * a, 0.2 - 0.4 * a, 0.3 * a, 0.5 + 0.2 * a, -a});
  }
  return {{"name", "short IRB140 path"}, {"q", q}, {"model", {{"robot", "irb140"}}}};
}

struct Solved {
  nlohmann::json problem;
  engine::SolveResult result;
};

Solved solve(const nlohmann::json& request) {
  const auto parsed = api::parse_problem(request);
  const auto out = api::solve_request(parsed);
  EXPECT_EQ(out.result.status, engine::SolveStatus::kOptimal) << out.result.message;
  return {api::solved_problem_json(request, parsed), out.result};
}

TEST(MaxVelocityCurve, BoundsTheOptimalProfileAndIsTouched) {
  const auto request = irb140_problem();
  const auto parsed = api::parse_problem(request);
  const auto out = api::solve_request(parsed);
  const auto mvc = engine::max_velocity_curve(parsed.problem, out.result.profile.s);
  std::size_t touching = 0;
  for (std::size_t i = 0; i < mvc.size(); ++i) {
    EXPECT_LE(out.result.profile.x[i], mvc[i] * (1 + 1e-6) + 1e-9) << i;
    if (out.result.profile.x[i] >= 0.99 * mvc[i]) ++touching;
  }
  EXPECT_GT(touching, 0u);
}

TEST(Figures, ProfileHasTheMvcTheAxesAndTheUnits) {
  const auto s = solve(irb140_problem());
  const std::string svg = profile_svg(s.problem, s.result);
  EXPECT_TRUE(parses_as_xml(svg));
  EXPECT_TRUE(has(svg, "ṡ [1/s]"));
  EXPECT_TRUE(has(svg, "s̈ [1/s²]"));
  EXPECT_TRUE(has(svg, "s [-]"));
  EXPECT_TRUE(has(svg, "maximum velocity curve (MVC)"));
  EXPECT_TRUE(has(svg, "time-optimal profile"));
  EXPECT_FALSE(has(svg, "pure time-optimal"));  // not weighted
  EXPECT_EQ(svg, profile_svg(s.problem, s.result));
}

TEST(Figures, ProfileOfAWeightedSolutionShowsThePureProfile) {
  auto s = solve(irb140_problem());
  // The pure profile as the stored result keeps it (decimated, read back through the JSON).
  nlohmann::json solution = api::summary_json(s.result, 0.0);
  solution["profile"] = api::profile_json(s.result);
  solution["pure_profile"] = api::pure_profile_json(s.result.profile);
  const auto back = api::solution_from_json(solution);
  ASSERT_TRUE(back.pure_profile.has_value());
  EXPECT_LE(back.pure_profile->s.size(), api::kPureProfileNodes);
  EXPECT_EQ(back.pure_profile->s.back(), s.result.profile.s.back());
  s.problem["options"]["derivative_weight"] = 1e-8;
  const std::string svg = profile_svg(s.problem, back);
  EXPECT_TRUE(has(svg, "pure time-optimal"));
  EXPECT_TRUE(has(svg, "weighted profile (ρ = 1e-08)"));
}

TEST(Figures, LimitsShowTorquesAndVelocitiesPerJointAgainstTheirLimits) {
  const auto s = solve(irb140_problem());
  const std::string svg = limits_svg(s.problem, s.result);
  EXPECT_TRUE(parses_as_xml(svg));
  for (const char* label : {"τ₁ [N·m]", "τ₆ [N·m]", "q̇₁ [rad/s]", "q̇₆ [rad/s]"}) EXPECT_TRUE(has(svg, label)) << label;
  EXPECT_TRUE(has(svg, ">limit</text>"));
  EXPECT_TRUE(has(svg, "stroke-dasharray=\"9 5\""));
}

TEST(Figures, LimitsWithoutAModelShowVelocitiesAndAccelerations) {
  const nlohmann::json request = {{"name", "kinematic"},
                                  {"q", {{0.0, 0.0}, {0.2, 0.1}, {0.5, 0.1}, {0.7, -0.2}, {1.0, 0.0}}},
                                  {"limits", {{"velocity", {1.0, 2.0}}, {"acceleration", {3.0, 4.0}}}}};
  const auto s = solve(request);
  const std::string svg = limits_svg(s.problem, s.result);
  EXPECT_TRUE(parses_as_xml(svg));
  EXPECT_TRUE(has(svg, "q̈₂ [rad/s²]"));
  EXPECT_FALSE(has(svg, "τ₁"));
}

// A synthetic log of the plan, as docs/formats.md §7.3 has it (one NaN to break a line).
nlohmann::json synthetic_log(const engine::SolveResult& plan, std::size_t n) {
  nlohmann::json log;
  const auto& p = plan.profile;
  for (std::size_t k = 0; k < n; ++k) {
    const double sigma = static_cast<double>(k) / static_cast<double>(n - 1);
    std::size_t i = 0;
    while (i + 1 < p.s.size() && p.s[i + 1] < sigma) ++i;
    log["t"].push_back(plan.traverse_time_s * sigma);
    log["sigma"].push_back(sigma);
    log["sigma_dot"].push_back(0.95 * std::sqrt(p.x[i]));
    log["sigma_ddot"].push_back(p.u[i]);
    log["sigma_ddot_min"].push_back(p.u[i] - 5.0);
    log["sigma_ddot_max"].push_back(k == n / 2 ? nlohmann::json(nullptr) : nlohmann::json(p.u[i] + 5.0));
    log["lambda"].push_back(1.0 - 0.3 * std::sin(3.14159 * sigma));
    nlohmann::json q = nlohmann::json::array(), qr = q, tau = q;
    for (int j = 0; j < 6; ++j) {
      q.push_back(0.1 * j + 1e-3 * std::sin(10 * sigma));
      qr.push_back(0.1 * j);
      tau.push_back(p.tau(static_cast<Eigen::Index>(i), j));
    }
    log["q"].push_back(q);
    log["q_ref"].push_back(qr);
    log["tau"].push_back(tau);
    log["tcp_m"].push_back({0.5 + 0.01 * sigma, 0.1 * sigma, 0.4});
    log["deviation_m"].push_back(1e-4 * sigma);
  }
  return log;
}

TEST(Figures, TrackingFiguresHaveTheirAxesLimitsAndLegend) {
  const auto s = solve(irb140_problem());
  const auto log = synthetic_log(s.result, 20000);
  const TrackingPlotData data{s.problem, s.result, log, 0.2, "test session"};
  const std::string speed = tracking_speed_svg(data), tcp = tracking_tcp_svg(data),
                    controls = tracking_controls_svg(data), errors = tracking_errors_svg(data),
                    lambda = tracking_lambda_svg(data);
  for (const std::string* svg : {&speed, &tcp, &controls, &errors, &lambda}) {
    EXPECT_TRUE(parses_as_xml(*svg));
    EXPECT_LT(svg->size(), 300u * 1024u) << "a 20000-period log";
    EXPECT_TRUE(has(*svg, "test session"));
    EXPECT_FALSE(has(*svg, "nan"));
  }
  EXPECT_TRUE(has(speed, "σ̇, ṡ [1/s]"));
  EXPECT_TRUE(has(speed, "σ̈ bounds used"));
  EXPECT_TRUE(has(tcp, "x [mm]"));
  EXPECT_TRUE(has(tcp, "deviation [mm]"));
  EXPECT_TRUE(has(tcp, "planned TCP path"));
  EXPECT_TRUE(has(controls, "τ₃ [N·m]"));
  EXPECT_TRUE(has(controls, "torque limit"));
  EXPECT_TRUE(has(errors, "e₆ [mrad]"));
  EXPECT_TRUE(has(errors, "t [s]"));
  EXPECT_TRUE(has(lambda, "λ floor (lambda_min = 0.2)"));
}

TEST(Figures, AVelocityReferencePlanShowsItsControlSignalAgainstItsBound) {
  // Paper Fig. 9: the velocity references u against their bound, in the plan's limits figure
  // and in the session's controls figure (the log's "tau" is u then; docs/formats.md §2.8).
  nlohmann::json request = irb140_problem();
  request["control"] = "velocity_reference";
  request["velocity_reference"] = {{"time_constant_s", 0.004}, {"bound_rad_s", 0.3}};
  const auto s = solve(request);
  ASSERT_EQ(s.result.profile.control.cols(), 6);
  const std::string limits = limits_svg(s.problem, s.result);
  EXPECT_TRUE(parses_as_xml(limits));
  for (const char* label : {"u₁ [rad/s]", "u₆ [rad/s]", "τ₁ [N·m]", "velocity references"}) {
    EXPECT_TRUE(has(limits, label)) << label;
  }
  nlohmann::json log = synthetic_log(s.result, 200);
  for (std::size_t k = 0; k < log["tau"].size(); ++k) {
    for (int j = 0; j < 6; ++j) log["tau"][k][j] = 0.3 * std::sin(0.01 * static_cast<double>(k) + j);
  }
  const std::string controls = tracking_controls_svg(TrackingPlotData{s.problem, s.result, log, 0.2, "vr session"});
  EXPECT_TRUE(parses_as_xml(controls));
  EXPECT_TRUE(has(controls, "joint velocity references"));
  EXPECT_TRUE(has(controls, "u₃ [rad/s]"));
  EXPECT_TRUE(has(controls, "u bound"));
  EXPECT_FALSE(has(controls, "τ₃ [N·m]"));
}

TEST(Figures, IdentificationDrawsTheBarAndTheForceArrows) {
  nlohmann::json samples;
  for (int k = 0; k < 300; ++k) {
    samples["t_s"].push_back(0.1 * k);
    samples["tcp_xy_m"].push_back({0.45, -0.15 + 0.001 * k});
    samples["force_xy_N"].push_back({10.0, -2.0});
  }
  const std::string svg = identification_path_svg({{"bar", "preset:straight"}}, nullptr, samples);
  EXPECT_TRUE(parses_as_xml(svg));
  EXPECT_TRUE(has(svg, "bar surface (true"));
  EXPECT_TRUE(has(svg, "measured planar force direction"));
  EXPECT_TRUE(has(svg, "y [mm]"));
  EXPECT_GE(std::count(svg.begin(), svg.end(), 'Z'), 30);  // arrow heads
}

}  // namespace
}  // namespace optrack::plot
