// Robots with gravity, friction and their own limits, read as a user writes them (problem
// JSON through the api layer): the built-in IRB140 on R1's path and the user-described arm of
// tests/data/arm3_gravity.json. Both solvers; the served nodes must hold every limit to 1e-9
// and every trajectory sample from 0.5 ms up to 1e-3, recomputed from the served samples with
// the model's public inverse_dynamics (tests/engine/served_check.hpp).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "optrack/api/problem_json.hpp"
#include "optrack/engine/solve.hpp"
#include "served_check.hpp"

namespace eng = optrack::engine;

namespace {

nlohmann::json read_json(const std::string& relative) {
  std::ifstream in(std::string(OPTRACK_SOURCE_DIR) + "/" + relative);
  return nlohmann::json::parse(in);
}

// What a user checks of an optimal result from its served samples: the nodes within 1e-9 of
// every limit, the samples at 0.5 ms and 4 ms within 1e-3, and the result's own check never
// below what the samples show (to 3e-5). Returns the nodes' excess.
double expect_served_within_limits(const eng::Problem& p, const eng::SolveResult& r) {
  const auto nodes = optrack::test::node_excess(p, r.profile);
  EXPECT_LE(nodes.relative, 1e-9) << nodes.where;
  for (double dt : {0.0005, 0.004}) {
    const auto samples = optrack::test::sample_excess(p, eng::sample_trajectory(p, r.profile, dt));
    EXPECT_LE(samples.relative, 1e-3) << "dt " << dt << ": " << samples.where;
    EXPECT_GE(r.limit_check->relative, samples.relative - 3e-5) << "dt " << dt << ": " << samples.where;
  }
  return nodes.relative;
}

nlohmann::json irb140_on_r1_path() {
  const nlohmann::json r1 = read_json("reference/R1.json");
  return {{"name", "IRB140 on R1's path"}, {"s", r1["s"]}, {"q", r1["q"]},
          {"model", {{"robot", "irb140"}}}};
}

nlohmann::json user_arm() {
  nlohmann::json q = nlohmann::json::array();
  const int n = 41;
  for (int i = 0; i < n; ++i) {
    const double s = static_cast<double>(i) / (n - 1);
    q.push_back({1.2 * s + 0.1 * std::sin(3 * s), -0.3 + 0.9 * s * s, 0.8 - 1.2 * s + 0.2 * std::sin(5 * s)});
  }
  return {{"name", "user arm"}, {"q", q}, {"model", {{"robot", read_json("tests/data/arm3_gravity.json")}}}};
}

void check_served(const nlohmann::json& body, eng::Method method) {
  const optrack::api::ProblemRequest req = optrack::api::parse_problem(body);
  const eng::Problem& p = req.problem;
  ASSERT_TRUE(p.model) << body["name"];
  EXPECT_TRUE(p.limits.torque_max.has_value());
  eng::SolveOptions o = req.options;
  o.method = method;
  const eng::SolveResult r = eng::solve(p, o);
  const std::string name = body["name"].get<std::string>() + " / " + eng::to_string(method);
  ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << name << ": " << r.message;
  const auto nodes = optrack::test::node_excess(p, r.profile);
  EXPECT_LE(nodes.relative, 1e-9) << name << ": " << nodes.where;
  for (double dt : {0.0005, 0.004}) {
    const auto samples = optrack::test::sample_excess(p, eng::sample_trajectory(p, r.profile, dt));
    EXPECT_LE(samples.relative, 1e-3) << name << " dt " << dt << ": " << samples.where;
    if (dt == 0.0005) {
      std::printf("    %-40s T = %.6f  nodes %+.1e  samples %+.2e  own check %+.2e\n", name.c_str(),
                  r.traverse_time_s, nodes.relative, samples.relative, r.limit_check->relative);
    }
  }
  ASSERT_TRUE(r.limit_check.has_value());
  EXPECT_LE(r.limit_check->relative, 1e-3) << name;
}

TEST(ServedRobot, Irb140OnTheR1PathWithItsOwnLimits) {
  for (auto m : {eng::Method::kReachability, eng::Method::kCollocation}) {
    check_served(irb140_on_r1_path(), m);
  }
}

TEST(ServedRobot, UserDescribedArmWithGravity) {
  for (auto m : {eng::Method::kReachability, eng::Method::kCollocation}) {
    check_served(user_arm(), m);
  }
}

// Coulomb friction jumps where a joint reverses. An outside check's 4-joint arm (Coulomb 0.5 N m
// on every joint) brakes joint 2 at its torque limit through a reversal: with nodes on either
// side only, the 0.5 ms samples were 7.5e-3 over the limit and the check said 4.6e-4. The
// reversal is a node whose rows hold for both friction signs (docs/method.md §2.2), on
// reachability's grid and on the grid collocation is served on alike; tests/data/
// irb140_coulomb_reversal.json is the IRB140 braking joint 1 at -400 N m through its reversal
// (without the reversal nodes both methods end numerical_error there, 1.35e-2 over). Both
// methods' nodes hold to 1e-9, their samples from 0.5 ms to 1e-3, and their own check is not
// below what the samples show at 0.5 ms, 0.1 ms or 10 us.
TEST(ServedRobot, CoulombFrictionThroughAJointReversal) {
  for (const char* file : {"tests/data/coulomb_reversal.json", "tests/data/irb140_coulomb_reversal.json"}) {
    const optrack::api::ProblemRequest req = optrack::api::parse_problem(read_json(file));
    const eng::Problem& p = req.problem;
    for (auto m : {eng::Method::kReachability, eng::Method::kCollocation}) {
      SCOPED_TRACE(std::string(file) + " / " + eng::to_string(m));
      eng::SolveOptions o = req.options;
      o.method = m;
      const eng::SolveResult r = eng::solve(p, o);
      ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << r.message;
      ASSERT_TRUE(r.limit_check.has_value());
      const auto nodes = optrack::test::node_excess(p, r.profile);
      EXPECT_LE(nodes.relative, 1e-9) << nodes.where;
      for (double dt : {0.0005, 0.0001, 0.00001}) {
        const auto samples = optrack::test::sample_excess(p, eng::sample_trajectory(p, r.profile, dt));
        std::printf("    %-40s %-13s dt %.0e  T = %.6f  nodes %+.1e  samples %+.2e  own check %+.2e\n",
                    file + 11, eng::to_string(m), dt, r.traverse_time_s, nodes.relative,
                    samples.relative, r.limit_check->relative);
        if (dt >= 0.0005) {
          EXPECT_LE(samples.relative, 1e-3) << "dt " << dt << ": " << samples.where;
        }
        EXPECT_GE(r.limit_check->relative, samples.relative - 3e-5) << "dt " << dt << ": " << samples.where;
      }
    }
  }
}

// Random arms with gravity, viscous and Coulomb friction (tests/data/random_arm_*.json, from a
// sweep of random robots) that failed numerical_error at some grids: nodes 3-5e-9 over their
// rows where two zero-inertia roots, or a root and a joint's reversal, were nodes a few 1e-9
// apart (reachability, and collocation's mesh, whose added boundaries made an element that
// long); the viscous-friction linearisation cycling between two profiles for 40 passes
// where a node sat halfway between its neighbour and a root, where the root's row loses its
// u coefficient (docs/method.md §2.2); and two reversals of a joint, or two roots of a row, in
// one interval of a coarse grid, missed (f'_j or a_k of one sign at both ends), the
// refinement then halving intervals next to them to 5e-14 of s (g105, g115). Every grid here is optimal with the nodes to 1e-9 and
// the samples to 1e-3, and never faster than the default grid's optimum by more than 1e-4.
TEST(ServedRobot, RandomArmsAtCoarseAndDefaultGrids) {
  struct Case {
    const char* file;
    eng::Method method;
    std::vector<int> grids;
  };
  const std::vector<Case> cases{
      {"tests/data/random_arm_p02.json", eng::Method::kReachability, {10, 11, 0}},
      {"tests/data/random_arm_p09.json", eng::Method::kReachability, {11, 16, 50, 0}},
      {"tests/data/random_arm_p09.json", eng::Method::kCollocation, {10, 13}},
      {"tests/data/random_arm_p10.json", eng::Method::kCollocation, {23}},
      {"tests/data/random_arm_p17.json", eng::Method::kReachability, {10, 13, 16, 23, 50}},
      {"tests/data/random_arm_p17.json", eng::Method::kCollocation, {11, 23, 0}},
      {"tests/data/random_arm_g105.json", eng::Method::kReachability, {10}},
      {"tests/data/random_arm_g115.json", eng::Method::kReachability, {10, 13, 16, 50}},
  };
  for (const Case& c : cases) {
    const optrack::api::ProblemRequest req = optrack::api::parse_problem(read_json(c.file));
    const eng::Problem& p = req.problem;
    eng::SolveOptions best_o = req.options;
    best_o.method = eng::Method::kReachability;
    const eng::SolveResult best = eng::solve(p, best_o);
    ASSERT_EQ(best.status, eng::SolveStatus::kOptimal) << c.file << ": " << best.message;
    for (int grid : c.grids) {
      SCOPED_TRACE(std::string(c.file) + " / " + eng::to_string(c.method) + " / grid " + std::to_string(grid));
      eng::SolveOptions o = req.options;
      o.method = c.method;
      o.grid_points = grid;
      const eng::SolveResult r = eng::solve(p, o);
      ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << r.message << " / " << r.stats.detail;
      ASSERT_TRUE(r.limit_check.has_value());
      EXPECT_LE(r.limit_check->relative, 1e-3);
      const auto nodes = optrack::test::node_excess(p, r.profile);
      EXPECT_LE(nodes.relative, 1e-9) << nodes.where;
      const auto samples = optrack::test::sample_excess(p, eng::sample_trajectory(p, r.profile, 0.0005));
      EXPECT_LE(samples.relative, 1e-3) << samples.where;
      EXPECT_GE(r.traverse_time_s, best.traverse_time_s * (1.0 - 1e-4));
      std::printf("    %-32s %-13s grid %4d  T = %.6f (default reachability %.6f)  nodes %+.1e  samples %+.2e\n",
                  c.file + 11, eng::to_string(c.method), grid, r.traverse_time_s, best.traverse_time_s,
                  nodes.relative, samples.relative);
    }
  }
}

// Paths that nearly stop (an outside check's): one joint whose f' dips to 0.8 % of its largest
// (q = 4 ((s - 1/2)^3 + 0.002 (s - 1/2))), with a torque or an acceleration limit, ended
// numerical_error at the default grid, "nodes 3.1e-08 over" while the rows said 1e-11: the
// forward pass relaxed each row by 1e-11 of its terms, which cancel there (a u and b x each
// 3000 times the limit; docs/method.md §2.2). Now optimal, the nodes to 1e-9 of the limit, the
// samples to 1e-3. And tests/data/nearstop_1joint_400.json, which Ipopt called infeasible
// after 641 iterations: a problem reachability does not find infeasible is not `infeasible`.
TEST(ServedRobot, PathsThatNearlyStop) {
  nlohmann::json s = nlohmann::json::array(), q = nlohmann::json::array();
  for (int k = 0; k < 30; ++k) {
    const double v = k / 29.0;
    s.push_back(v);
    q.push_back({4.0 * (std::pow(v - 0.5, 3) + 0.002 * (v - 0.5))});
  }
  for (const bool torque : {true, false}) {
    nlohmann::json body{{"name", torque ? "near stop, torque" : "near stop, acceleration"}, {"s", s}, {"q", q}};
    if (torque) {
      body["model"] = {{"inertia", {{1.0}}}};
      body["limits"] = {{"torque_min", {-1.0}}, {"torque_max", {1.0}}};
    } else {
      body["limits"] = {{"acceleration", {1.0}}};
    }
    const optrack::api::ProblemRequest req = optrack::api::parse_problem(body);
    const eng::Problem& p = req.problem;
    const eng::SolveResult r = eng::solve(p, req.options);
    SCOPED_TRACE(body["name"].get<std::string>());
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << r.message;
    const auto nodes = optrack::test::node_excess(p, r.profile);
    EXPECT_LE(nodes.relative, 1e-9) << nodes.where;
    const auto samples = optrack::test::sample_excess(p, eng::sample_trajectory(p, r.profile, 0.0005));
    EXPECT_LE(samples.relative, 1e-3) << samples.where;
    EXPECT_NEAR(r.traverse_time_s, 2.00798, 1e-4);
  }
  const optrack::api::ProblemRequest req = optrack::api::parse_problem(read_json("tests/data/nearstop_1joint_400.json"));
  eng::SolveOptions o = req.options;
  o.method = eng::Method::kCollocation;
  const eng::SolveResult r = eng::solve(req.problem, o);
  EXPECT_NE(r.status, eng::SolveStatus::kInfeasible) << r.message;
}

// Paths that stop (f' = 0 for every joint at once; docs/method.md §2.2, "Paths that stop"). A
// 1-joint out-and-back path, and two outside-check problems whose splines through samples at
// random time stamps stop 15 and 17 times (6 joints, torque limits; 4 joints, velocity and
// acceleration limits). Reachability answered `unsupported` (700 times the acceleration limit
// between the nodes after 16 refinements: the greedy pass came into a stop with the control
// point near twice the stop's bound on x and left it near zero); with the stops as nodes and
// the control points beside them capped it is optimal, the nodes to 1e-9 and the served
// samples to 1e-3, and on the out-and-back path T converges with the grid (5.6950346 /
// 5.6950131 / 5.6950102 / 5.6950100 s at 500 / 2000 / 8000 / 32000 points). Collocation, the
// second method, lands above it.
TEST(ServedRobot, PathsThatStop) {
  struct Case {
    std::string name;
    nlohmann::json body;
    std::vector<int> grids;
  };
  const nlohmann::json out_and_back = nlohmann::json::array({{0.0}, {1.0}, {0.2}, {0.8}});
  std::vector<Case> cases{
      {"out and back, acceleration", {{"q", out_and_back}, {"limits", {{"acceleration", {1.0}}}}}, {500, 0, 8000}},
      {"out and back, torque",
       {{"q", out_and_back}, {"model", {{"inertia", {{1.0}}}}}, {"limits", {{"torque_min", {-5.0}}, {"torque_max", {5.0}}}}},
       {0}},
      {"tests/data/stops_6joint_p37.json", read_json("tests/data/stops_6joint_p37.json"), {0}},
      {"tests/data/stops_4joint_p44.json", read_json("tests/data/stops_4joint_p44.json"), {0}},
  };
  for (const Case& c : cases) {
    const optrack::api::ProblemRequest req = optrack::api::parse_problem(c.body);
    const eng::Problem& p = req.problem;
    double previous = std::numeric_limits<double>::infinity(), reach_default = 0.0;
    for (const eng::Method m : {eng::Method::kReachability, eng::Method::kCollocation}) {
      for (int grid : m == eng::Method::kReachability ? c.grids : std::vector<int>{0}) {
        SCOPED_TRACE(c.name + " / " + eng::to_string(m) + " / grid " + std::to_string(grid));
        eng::SolveOptions o = req.options;
        o.method = m;
        o.grid_points = grid;
        const eng::SolveResult r = eng::solve(p, o);
        ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << r.message << " / " << r.stats.detail;
        ASSERT_TRUE(r.limit_check.has_value());
        const double nodes = expect_served_within_limits(p, r);
        std::printf("    %-34s %-13s grid %5d  T = %.7f  nodes %+.1e  check %+.2e\n", c.name.c_str(),
                    eng::to_string(m), grid, r.traverse_time_s, nodes, r.limit_check->relative);
        if (m == eng::Method::kReachability) {
          EXPECT_NE(r.stats.detail.find("the path stops at s = "), std::string::npos) << r.stats.detail;
          EXPECT_LT(r.traverse_time_s, previous);  // the grids in increasing order
          previous = r.traverse_time_s;
          if (grid == 0) reach_default = r.traverse_time_s;
          if (c.name == "out and back, acceleration") {
            EXPECT_NEAR(r.traverse_time_s, 5.69501, (grid == 500 ? 1e-4 : 1e-5) * 5.69501);
            EXPECT_GE(r.traverse_time_s, 5.69501 * (1.0 - 1e-7));
          }
        } else {
          EXPECT_GE(r.traverse_time_s, reach_default * (1.0 - 1e-5));
        }
      }
    }
  }
}

// Next to rest (tests/data/arm3_rest_peak.json, an outside check's 3-joint arm with gravity,
// viscous and Coulomb friction): ṡ grows like the square root of the distance, so a row with
// viscous friction peaks within the first 0.1 % of the first interval of a coarse grid, 3 ms
// into the motion, where the check's equally spaced points did not look: it reported 2.6e-4
// of a torque limit while the served samples every 10 µs showed 3.9e-4 (and named a velocity
// row at other grids). The check's points there are now also graded in time (docs/method.md
// §2.7): its value within 3e-5 of the samples' at 10 µs, the same joint and kind.
TEST(ServedRobot, CheckSeesThePeakJustAfterRest) {
  const optrack::api::ProblemRequest req = optrack::api::parse_problem(read_json("tests/data/arm3_rest_peak.json"));
  const eng::Problem& p = req.problem;
  for (int grid : {10, 14, 15}) {
    SCOPED_TRACE(grid);
    eng::SolveOptions o = req.options;
    o.method = eng::Method::kReachability;
    o.grid_points = grid;
    const eng::SolveResult r = eng::solve(p, o);
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << r.message;
    ASSERT_TRUE(r.limit_check.has_value());
    const auto samples = optrack::test::sample_excess(p, eng::sample_trajectory(p, r.profile, 1e-5));
    std::printf("    grid %d  check %.4e (%s)  samples at 10 us %.4e (%s)\n", grid, r.limit_check->relative,
                r.limit_check->row ? eng::to_string(r.limit_check->row->kind) : "-", samples.relative,
                samples.where.c_str());
    EXPECT_LE(samples.relative, 1e-3) << samples.where;
    EXPECT_GE(r.limit_check->relative, samples.relative - 3e-5) << samples.where;
    ASSERT_TRUE(r.limit_check->row.has_value());
    EXPECT_EQ(r.limit_check->row->kind, eng::RowKind::kTorque);
    EXPECT_EQ(r.limit_check->row->joint, 0);
  }
}

// A coarse collocation grid on a 3-joint arm with gravity and friction (tests/data/
// colloc_coarse_grid.json, an outside check's): at 10 and 11 points the last element's cubic
// crossed zero before the rest end, the served profile had to stop there, and the result said
// "infeasible" of a path reachability solves. On a stretch where the cubic falls below half its
// chord the served profile's cap is the chord (docs/method.md §2.3): optimal, within the limits,
// and never faster than reachability's optimum (measured 1.9 % and 2.1 % slower: 9 and 10 elements).
TEST(ServedRobot, CoarseCollocationGridIsServedNotCalledInfeasible) {
  const optrack::api::ProblemRequest req =
      optrack::api::parse_problem(read_json("tests/data/colloc_coarse_grid.json"));
  const eng::Problem& p = req.problem;
  eng::SolveOptions ro = req.options;
  ro.method = eng::Method::kReachability;
  ro.grid_points = 0;
  const eng::SolveResult best = eng::solve(p, ro);
  ASSERT_EQ(best.status, eng::SolveStatus::kOptimal) << best.message;
  for (int grid : {10, 11}) {
    SCOPED_TRACE(grid);
    eng::SolveOptions o = req.options;
    o.method = eng::Method::kCollocation;
    o.grid_points = grid;
    const eng::SolveResult r = eng::solve(p, o);
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << r.message << " / " << r.stats.detail;
    ASSERT_TRUE(r.limit_check.has_value());
    EXPECT_LE(r.limit_check->relative, 1e-3);
    const double nodes = expect_served_within_limits(p, r);
    EXPECT_GE(r.traverse_time_s, best.traverse_time_s * (1.0 - 1e-5));
    EXPECT_LE(r.traverse_time_s, best.traverse_time_s * 1.05);
    std::printf("    grid %d  T = %.6f (reachability %.6f)  nodes %+.1e  own check %+.2e\n", grid,
                r.traverse_time_s, best.traverse_time_s, nodes, r.limit_check->relative);
  }
}

// Coupled inertia with one tight and one loose torque limit (tests/data/coupled_inertia_zi*.json):
// at a zero-inertia point of the tight row the optimal profile dips through a notch about 1e-6
// of s wide, braked and driven by the loose row. Eight refinement rounds were not enough (0.1
// to 0.4 % over, numerical_error); the solve must be optimal at default settings, hold the
// limits on its 0.5 ms samples, and agree with collocation, the independent second method.
TEST(ServedRobot, CoupledInertiaThroughAZeroInertiaNotch) {
  for (const char* file : {"tests/data/coupled_inertia_zi.json", "tests/data/coupled_inertia_zi_viscous.json"}) {
    SCOPED_TRACE(file);
    const optrack::api::ProblemRequest req = optrack::api::parse_problem(read_json(file));
    const eng::Problem& p = req.problem;
    const eng::SolveResult r = eng::solve(p, req.options);
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << r.message;
    ASSERT_TRUE(r.limit_check.has_value());
    const auto samples = optrack::test::sample_excess(p, eng::sample_trajectory(p, r.profile, 0.0005));
    EXPECT_LE(samples.relative, 1e-3) << samples.where;
    EXPECT_GE(r.limit_check->relative, samples.relative - 3e-5) << samples.where;
    eng::SolveOptions o = req.options;
    o.method = eng::Method::kCollocation;
    const eng::SolveResult c = eng::solve(p, o);
    ASSERT_EQ(c.status, eng::SolveStatus::kOptimal) << c.message;
    EXPECT_NEAR(c.traverse_time_s, r.traverse_time_s, 1e-3 * r.traverse_time_s);
  }
}

// A user's robot whose joints have different kinds of limits: joint 0 alone an acceleration
// limit, joint 2 no velocity limit. Each limit a joint has is imposed (the others' entries are
// 1e15, "no limit"), none is dropped because another joint lacks it: the plan's |q̈0| stays
// within 4 rad/s², recomputed from its 0.5 ms samples, and it is slower than without it.
TEST(ServedRobot, LimitsSomeJointsLackAreImposedOnTheJointsThatHaveThem) {
  nlohmann::json body = user_arm();
  auto& joints = body["model"]["robot"]["joints"];
  for (auto& j : joints) j["limits"].erase("acceleration_rad_s2");
  const eng::SolveResult free = eng::solve(optrack::api::parse_problem(body).problem, {});
  ASSERT_EQ(free.status, eng::SolveStatus::kOptimal) << free.message;
  joints[0]["limits"]["acceleration_rad_s2"] = 4.0;
  joints[2]["limits"].erase("velocity_rad_s");
  const optrack::api::ProblemRequest req = optrack::api::parse_problem(body);
  const eng::Limits& lim = req.problem.limits;
  ASSERT_TRUE(lim.acceleration.has_value());
  EXPECT_EQ((*lim.acceleration)[0], 4.0);
  EXPECT_EQ((*lim.acceleration)[1], 1e15);
  ASSERT_TRUE(lim.velocity.has_value());
  EXPECT_EQ((*lim.velocity)[0], 2.0);
  EXPECT_EQ((*lim.velocity)[2], 1e15);
  const eng::SolveResult r = eng::solve(req.problem, {});
  ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << r.message;
  EXPECT_GT(r.traverse_time_s, free.traverse_time_s * 1.01);
  const auto samples = optrack::test::sample_excess(req.problem,
                                                    eng::sample_trajectory(req.problem, r.profile, 0.0005));
  EXPECT_LE(samples.relative, 1e-3) << samples.where;
  // The problem as solved names the same limits, and reads back to them.
  const nlohmann::json solved = optrack::api::solved_problem_json(body, req);
  EXPECT_EQ(solved["limits"]["acceleration"][0], 4.0);
  EXPECT_EQ(solved["limits"]["acceleration"][2], 1e15);
}

}  // namespace

namespace {

TEST(ServedProfile, ResultsStoredBeforeTheRepresentationAreReadWithXLinear) {
  // A result stored before "representation" (docs/formats.md §6.3): x linear between nodes and
  // sddot the interval's constant. Case 1 (q = s, |s''| <= 1) with the switch at a node is
  // exact in that form: the samples must be q = t^2 / 2 and 1 - (2 - t)^2 / 2.
  nlohmann::json s = nlohmann::json::array(), x = s, u = s, t = s;
  for (int i = 0; i <= 10; ++i) {
    const double si = i / 10.0;
    s.push_back(si);
    x.push_back(2.0 * std::min(si, 1.0 - si));
    u.push_back(si < 0.5 ? 1.0 : -1.0);
    t.push_back(si <= 0.5 ? std::sqrt(2.0 * si) : 2.0 - std::sqrt(2.0 * (1.0 - si)));
  }
  const nlohmann::json stored{{"status", "optimal"}, {"method", "reachability"},
                              {"traverse_time_s", 2.0},
                              {"profile", {{"s", s}, {"x", x}, {"sddot", u}, {"t", t}}}};
  const eng::SolveResult r = optrack::api::solution_from_json(stored);
  EXPECT_TRUE(r.profile.linear_x);
  const nlohmann::json problem{{"q", {{0.0}, {0.25}, {0.5}, {0.75}, {1.0}}},
                               {"model", {{"inertia", {{1.0}}}}},
                               {"limits", {{"torque_min", {-1.0}}, {"torque_max", {1.0}}}}};
  const auto req = optrack::api::parse_problem(problem);
  const eng::Trajectory traj = eng::sample_trajectory(req.problem, r.profile, 0.05);
  for (std::size_t k = 0; k < traj.t.size(); ++k) {
    const double tk = traj.t[k];
    const double q = tk < 1.0 ? 0.5 * tk * tk : 1.0 - 0.5 * (2.0 - tk) * (2.0 - tk);
    EXPECT_NEAR(traj.q(static_cast<Eigen::Index>(k), 0), q, 1e-9) << tk;
  }
  // A result of this version says which representation it has.
  const nlohmann::json served = optrack::api::profile_json(eng::solve(req.problem, req.options));
  EXPECT_EQ(served["representation"], "linear_sddot");
}

}  // namespace


// Problems without a solution must say what goes wrong (outside check 15, defect D2;
// tests/data/infeasible_*.json, the check's problems with a "description"). The 3-joint arm's
// shoulder (joint 1) cannot be held at rest (static torque -23.335 N m at q2 = 0 against
// torque_min -15 N m) on s in [0, 0.592] of grav_over_start, [0.408, 1] of grav_over_end and all
// of grav_over_limit: the message names the joint, the whole stretch (from s = 0 where it
// starts there, it once began at the node where the backward pass failed, 0.240704), the
// static torque at its worst point without Coulomb friction (zero at rest), and a start or end
// at rest in the stretch (it once said only "sdot_end = 0 is outside the limits at s = 1 or
// cannot be reached"). Collocation answers `infeasible` with reachability's reason (it iterated
// to Maximum_Iterations_Exceeded on grav_over_limit). coulomb1g's joint can be held at rest
// (4.905 N m, torque_max 5) but not move: Coulomb friction adds 2 N m as soon as it moves (it
// was told "cannot be held at rest ... static torque up to 6.90478 N m").
TEST(ServedRobot, InfeasibleProblemsSayWhatGoesWrong) {
  struct Case {
    const char* file;
    std::vector<std::string> facts;
  };
  const std::vector<Case> cases = {
      {"tests/data/infeasible_grav_over_start.json",
       {"joint 1 (0-based) cannot be held at rest", "s in [0, 0.6", "static torque up to -23.3",
        "torque_min -15 N m", "starting at rest (sdot_start = 0) is itself impossible",
        "at s = 0 the static torque is -23.33"}},
      {"tests/data/infeasible_grav_over_end.json",
       {"joint 1 (0-based) cannot be held at rest", "s in [0.39", ", 1]", "static torque up to -23.3",
        "torque_min -15 N m", "ending at rest (sdot_end = 0) is itself impossible",
        "at s = 1 the static torque is -23.33"}},
      {"tests/data/infeasible_grav_over_limit.json",
       {"joint 1 (0-based) cannot be held at rest", "s in [0, 1]", "static torque up to -23.33",
        "torque_min -15 N m", "sdot_start = 0", "sdot_end = 0"}},
      {"tests/data/infeasible_coulomb1g.json",
       {"joint 0 (0-based) can be held at rest but cannot move slowly", "the static torque 4.90",
        "Coulomb friction adds 2", "torque_max 5 N m", "cannot start moving from rest (sdot_start = 0)"}},
  };
  for (const Case& c : cases) {
    const optrack::api::ProblemRequest req = optrack::api::parse_problem(read_json(c.file));
    for (auto m : {eng::Method::kReachability, eng::Method::kCollocation}) {
      SCOPED_TRACE(std::string(c.file) + " / " + eng::to_string(m));
      eng::SolveOptions o = req.options;
      o.method = m;
      const eng::SolveResult r = eng::solve(req.problem, o);
      EXPECT_EQ(r.status, eng::SolveStatus::kInfeasible) << r.message;
      if (m == eng::Method::kCollocation) {
        EXPECT_NE(r.message.find("found by reachability"), std::string::npos) << r.message;
      }
      for (const std::string& fact : c.facts) {
        EXPECT_NE(r.message.find(fact), std::string::npos) << "\"" << fact << "\" not in: " << r.message;
      }
      if (std::string(c.file).find("coulomb") != std::string::npos) {
        EXPECT_EQ(r.message.find("cannot be held at rest"), std::string::npos) << r.message;
      }
    }
  }
}
