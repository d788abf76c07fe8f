// Reachability (docs/method.md §2.2): what is particular to it. The exact times and the limits
// of the served results, shared with collocation, are in solver_cases_test.cpp.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <numbers>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "analytic_cases.hpp"
#include "nodal_reachability.hpp"
#include "optrack/engine/constraints.hpp"
#include "optrack/engine/limit_check.hpp"
#include "optrack/engine/solve.hpp"
#include "optrack/engine/speed_profile.hpp"
#include "reference_problem.hpp"
#include "served_check.hpp"

namespace eng = optrack::engine;
using optrack::test::analytic_cases;
using optrack::test::load_reference;
using optrack::test::torque_problem;

namespace {

eng::SolveResult solve_on(const eng::Problem& problem, int grid_points) {
  eng::SolveOptions options;
  options.method = eng::Method::kReachability;
  options.grid_points = grid_points;
  return eng::solve_reachability(problem, options);
}

double rel_error(const eng::SolveResult& r, double exact) {
  return r.traverse_time_s / exact - 1.0;
}

const optrack::test::ReferenceProblem& r1() {
  static const auto ref = load_reference("R1");
  return ref;
}
const optrack::test::ReferenceProblem& r2() {
  static const auto ref = load_reference("R2");
  return ref;
}

// Least-squares slope of log |e| against log N.
double convergence_order(const std::vector<int>& intervals, const std::vector<double>& errors) {
  const auto n = static_cast<double>(intervals.size());
  double mn = 0, me = 0;
  for (std::size_t k = 0; k < intervals.size(); ++k) {
    mn += std::log(intervals[k]) / n;
    me += std::log(std::abs(errors[k])) / n;
  }
  double sxy = 0, sxx = 0;
  for (std::size_t k = 0; k < intervals.size(); ++k) {
    const double dx = std::log(intervals[k]) - mn;
    sxy += dx * (std::log(std::abs(errors[k])) - me);
    sxx += dx * dx;
  }
  return -sxy / sxx;
}

}  // namespace

// --- convergence (docs/method.md §6.1) --------------------------------------------------------

TEST(Reachability, ConvergesLikeOneOverNSquared) {
  // Pendulum (case 6): rows at the nodes, u linear (a trapezoidal rule for x' = 2u along a
  // constrained arc) and the graded grid give O(N^-2). Measured errors at 201/401/801/1601
  // points: see docs/method.md §6.1.
  const auto cases = analytic_cases();
  const auto& c = cases[5];
  ASSERT_EQ(c.name, "pendulum");
  std::vector<int> intervals{200, 400, 800, 1600};
  std::vector<double> errors;
  for (int n : intervals) {
    const eng::SolveResult r = solve_on(c.problem, n + 1);
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal);
    errors.push_back(rel_error(r, c.exact_time_s));
    EXPECT_GT(errors.back(), 0.0);  // conservative from above here
  }
  const double order = convergence_order(intervals, errors);
  EXPECT_GT(order, 1.8);
  EXPECT_LT(order, 2.4);
}

TEST(Reachability, ReferenceProblemsOnGridsUpTo20000) {
  // TOPP-RA failed on R2 at exactly 5000 points (reference/README.md); every grid must work
  // here, and the error must follow an O(N^-2) bound.
  for (const auto* ref : {&r1(), &r2()}) {
    for (int points : {100, 500, 1000, 4999, 5000, 5001, 10007, 20000}) {
      const eng::SolveResult r = solve_on(ref->problem, points);
      ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << points << ": " << r.message;
      const double n = points - 1;
      EXPECT_LT(std::abs(rel_error(r, ref->traverse_time_s)), 40.0 / (n * n)) << points;
    }
  }
}

TEST(Reachability, ViscousFrictionConvergesToTheReference) {
  // R2 with viscous friction: the d sqrt(x) rows are linearised until they hold at the nodes,
  // and T converges to the reference (reference_problem.hpp, cross-checked with collocation).
  // Near a rest end x ≈ a t + b t^1.5 with friction (docs/method.md §2.4), so the error is not
  // monotone in N (measured +5.6e-7, -9.8e-8, -1.3e-7, -8e-9 at 1000 ... 8000 intervals); it
  // stays within 10 / N^2, and within 1e-6 at the default grid.
  const auto ref = optrack::test::r2_with_friction();
  for (int n : {1000, 2000, 4000, 8000}) {
    const eng::SolveResult r = solve_on(ref.problem, n + 1);
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << r.message;
    EXPECT_LT(std::abs(rel_error(r, ref.traverse_time_s)), 10.0 / (1.0 * n * n)) << n;
    EXPECT_NE(r.stats.detail.find("viscous friction in"), std::string::npos) << r.stats.detail;
  }
  const eng::SolveResult r = solve_on(ref.problem, 0);
  EXPECT_LT(std::abs(rel_error(r, ref.traverse_time_s)), 1e-6);
  // Friction is a net drag against the torque limits on this path.
  EXPECT_GT(r.traverse_time_s, r2().traverse_time_s);
}

// --- properties of the profile (docs/method.md §3.2) -----------------------------------------

TEST(Reachability, ProfileProperties) {
  for (const auto* ref : {&r1(), &r2()}) {
    const eng::SolveResult r = solve_on(ref->problem, 0);
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal);
    const eng::Profile& p = r.profile;
    EXPECT_EQ(r.stats.grid_points, 2000);
    // The grid, its zero-inertia points and refinements.
    EXPECT_GE(p.s.size(), 2000u);
    int inactive = 0;
    for (const auto& a : p.active) inactive += a ? 0 : 1;
    // Some row binds almost everywhere (Chen & Desrochers); the exceptions are O(1/N) and
    // sit next to switches.
    EXPECT_LE(inactive, static_cast<int>(p.s.size()) / 100);
    if (ref->problem.model) {
      EXPECT_EQ(p.tau.rows(), static_cast<Eigen::Index>(p.s.size()));
      EXPECT_EQ(p.tau.cols(), 6);
    } else {
      EXPECT_EQ(p.tau.size(), 0);
    }
  }
}

TEST(Reachability, ActiveRowsOfTheTrapezoid) {
  const auto cases = analytic_cases();
  const auto& c = cases[2];
  ASSERT_EQ(c.name, "trapezoid");
  const eng::SolveResult r = solve_on(c.problem, 1001);
  ASSERT_EQ(r.status, eng::SolveStatus::kOptimal);
  const auto at = [&](double s) {
    std::size_t i = 0;
    while (r.profile.s[i + 1] <= s) ++i;
    return r.profile.active[i];
  };
  ASSERT_TRUE(at(0.05) && at(0.5) && at(0.95));
  EXPECT_EQ(at(0.05)->kind, eng::RowKind::kAcceleration);
  EXPECT_EQ(at(0.5)->kind, eng::RowKind::kVelocity);
  EXPECT_EQ(at(0.95)->kind, eng::RowKind::kAcceleration);
}

TEST(Reachability, ZeroInertiaPointsAreNodes) {
  // R1's acceleration row of joint 3 has zero inertia where f_3' = 0 (s = 0.1363, 0.5363,
  // 0.9363, reference path): each is a node, where the row bounds x alone.
  const eng::SolveResult r = solve_on(r1().problem, 0);
  ASSERT_EQ(r.status, eng::SolveStatus::kOptimal);
  int at_zero = 0;
  for (double s : r.profile.s) {
    if (std::abs(r1().problem.path.evaluate(s).d1[3]) < 1e-9) ++at_zero;
  }
  EXPECT_GE(at_zero, 3);
}

TEST(Reachability, ARefinementReusesTheRoundBeforeToTheBit) {
  // After a split the passes and the check run again only where the split can change them
  // (nodal_reachability.cpp, PreviousRound); everything served must equal a solve that
  // recomputes every stage and every interval, bit for bit. (The check may keep an interval
  // whose nodes moved by up to 1e-12 of their values, kCheckReuse; in these cases its figures
  // still come out bit for bit the same, and the test holds them to that.) R1 and R2 on coarse grids refine
  // several times; R1 at its default grid once; the analytic cases cover rest and speed ends.
  struct Case {
    std::string name;
    const eng::Problem* problem;
    int points;
  };
  std::vector<Case> cases = {{"R1/100", &r1().problem, 100},   {"R1/300", &r1().problem, 300},
                             {"R1/2000", &r1().problem, 2000}, {"R2/100", &r2().problem, 100},
                             {"R2/250", &r2().problem, 250}};
  const auto analytic = analytic_cases();
  for (const auto& c : analytic) cases.push_back({c.name, &c.problem, 60});
  int refined = 0;
  for (const auto& [name, problem_ptr, points] : cases) {
    SCOPED_TRACE(name);
    const eng::Problem& problem = *problem_ptr;
    const eng::PathConstraints constraints(problem);
    eng::SolveResult full, reused;
    for (bool reuse : {false, true}) {
      eng::internal::NodalGrid grid(constraints, eng::internal::graded_grid(points),
                                    problem.sdot_start * problem.sdot_start,
                                    problem.sdot_end * problem.sdot_end);
      eng::internal::solve_and_check(problem, grid, "x", reuse ? reused : full, reuse);
    }
    ASSERT_EQ(full.status, reused.status) << full.message << " / " << reused.message;
    EXPECT_EQ(full.stats.detail, reused.stats.detail);
    if (full.stats.detail.find(" 0 refinements") == std::string::npos) ++refined;
    EXPECT_EQ(full.profile.s, reused.profile.s);
    EXPECT_EQ(full.profile.x, reused.profile.x);
    EXPECT_EQ(full.profile.u, reused.profile.u);
    EXPECT_EQ(full.profile.t, reused.profile.t);
    EXPECT_EQ(full.traverse_time_s, reused.traverse_time_s);
    ASSERT_TRUE(full.limit_check && reused.limit_check);
    EXPECT_EQ(full.limit_check->relative, reused.limit_check->relative);
    EXPECT_EQ(full.limit_check->at_nodes, reused.limit_check->at_nodes);
    EXPECT_EQ(full.limit_check->s, reused.limit_check->s);
    EXPECT_EQ(full.limit_check->t, reused.limit_check->t);
    EXPECT_EQ(full.limit_check->points, reused.limit_check->points);
  }
  EXPECT_GE(refined, 4);  // the comparison is about refinements: most cases must have one
}

// --- the profile's own check (limit_check.hpp) --------------------------------------------------

TEST(Reachability, TheCheckFindsAKnownExcess) {
  // Case 1 (tau = s'', |tau| <= 1) with a hand-made profile: accelerate with u = 1.01 to
  // s = 1/2, then brake with -1.01. Every torque sample is 1.01: an excess of 1e-2 at the
  // nodes and between them, found by the check wherever it is.
  const auto p = torque_problem(1.0, optrack::test::unit_inertia(), -1.0, 1.0);
  eng::Profile prof;
  const int n = 101;
  for (int i = 0; i < n; ++i) {
    const double s = static_cast<double>(i) / (n - 1);
    prof.s.push_back(s);
    prof.x.push_back(2.02 * std::min(s, 1.0 - s));
    prof.u.push_back(s < 0.5 ? 1.01 : (s > 0.5 ? -1.01 : 0.0));
  }
  const eng::LimitExcess e = eng::check_limits(p, prof);
  ASSERT_TRUE(e.row.has_value());
  EXPECT_EQ(e.row->kind, eng::RowKind::kTorque);
  EXPECT_NEAR(e.relative, 0.01, 1e-12);
  EXPECT_NEAR(e.at_nodes, 0.01, 1e-12);
}

TEST(Reachability, CoarseGridsOnCoarselySampledPathsHoldTheLimitsBetweenNodes) {
  // An outside check's velocity-limited 4-joint problems (seeded random sums of sines): with a
  // coarse grid an interval spans several pieces of the path's spline, and limits rise steeply
  // into nodes. The check before 2026-12-18 passed them at 1.2e-4 and 4.1e-4 while the 0.5 ms
  // samples exceeded a velocity limit by 6.9 % and 0.87 % (docs/method.md §2.7).
  struct Case {
    const char* name;
    int grid;
    std::vector<double> s;
    std::vector<std::vector<double>> q;
    std::vector<double> velocity;
  };
  const std::vector<Case> cases = {
  {"30 samples, 10 grid points", 10, {0.0, 0.034482758620689655, 0.06896551724137931, 0.10344827586206896, 0.13793103448275862, 0.1724137931034483, 0.20689655172413793, 0.2413793103448276, 0.27586206896551724, 0.3103448275862069, 0.3448275862068966, 0.3793103448275862, 0.41379310344827586, 0.4482758620689655, 0.4827586206896552, 0.5172413793103449, 0.5517241379310345, 0.5862068965517241, 0.6206896551724138, 0.6551724137931034, 0.6896551724137931, 0.7241379310344828, 0.7586206896551724, 0.7931034482758621, 0.8275862068965517, 0.8620689655172413, 0.896551724137931, 0.9310344827586207, 0.9655172413793104, 1.0},
    {{-0.00766960752842509, 0.6305863498825136, -0.3535997965640427, -0.4396958125474043},
      {0.08076394212615896, 0.5741050433409797, -0.6323477491945866, -0.45386502930076117},
      {0.15418737591915388, 0.5086810214439668, -0.8198088248628417, -0.44681202171876405},
      {0.19841835773223987, 0.4349279606276256, -0.8811742794078757, -0.41886658059709214},
      {0.20958725907786263, 0.3536677827074199, -0.8046457149081326, -0.37133540370346774},
      {0.1956849490444653, 0.2659230182584139, -0.6036213386227384, -0.306440996042328},
      {0.1737382580816925, 0.1729015532393918, -0.31422808563599985, -0.2272177479909543},
      {0.16364068083133704, 0.0759740903670042, 0.011344312557487857, -0.13737005057791207},
      {0.18093252031853416, -0.023355018803570732, 0.31447526358745903, -0.041099082275692145},
      {0.23121918141210335, -0.12348261669115061, 0.5409309779541269, 0.057093633435390034},
      {0.308287523443036, -0.22274604437632026, 0.6508684395145105, 0.1526167143020493},
      {0.3965732726502227, -0.3194654883687559, 0.6261767045392854, 0.24100360722923955},
      {0.476992256654547, -0.4119878043674911, 0.4737987736346796, 0.3181214393386621},
      {0.5339051524673301, -0.4987301759528012, 0.22442029519081277, 0.3803642665111935},
      {0.5606096209331648, -0.5782219611818732, -0.07323218060686489, 0.42482168332618087},
      {0.5613736503724746, -0.6491431474831161, -0.3614290880347367, 0.44941491038422465},
      {0.5493812731096767, -0.7103579721060839, -0.5841408652806672, 0.4529939957214999},
      {0.5415182390476138, -0.7609424655408976, -0.6974272905945876, 0.43539158528550315},
      {0.5520776553850892, -0.80020492971713, -0.6775922961658486, 0.39743074822454716},
      {0.5877830723697778, -0.8276986598810836, -0.5255964681849956, 0.3408864910891628},
      {0.645914750618872, -0.8432265453307342, -0.26691120744788904, 0.26840276049857165},
      {0.7160546840075394, -0.846837524829547, 0.05315886314461667, 0.18336881513531056},
      {0.7845566915754661, -0.838815212054227, 0.3778209559474291, 0.08976074777612271},
      {0.8398552051372181, -0.8196593294655625, 0.6492644093838885, -0.008044432387171535},
      {0.8765211344712991, -0.7900608809263222, 0.8193211137688662, -0.10547346383278533},
      {0.896599930651501, -0.7508722410948866, 0.8583458041681267, -0.19797067333491353},
      {0.907936951519947, -0.7030735320439274, 0.7606749816183817, -0.281210994180502},
      {0.9204136833318852, -0.6477367862232317, 0.5456556316868989, -0.35130220148178193},
      {0.941791299914293, -0.5859894543151676, 0.2540537956874053, -0.4049669082861269},
      {0.9748928669694165, -0.5189788044581619, -0.05949295517595268, -0.43969581254740414}},
    {0.7517610750025951, 2.662741647370784, 2.056924901481325, 0.9628429897592363}},
  {"6 samples, 100 grid points", 100, {0.0, 0.2, 0.4, 0.6, 0.8, 1.0},
    {{0.03946487459066888, -0.45147548018482675, 0.11660954950233415, -0.2156908395033349},
      {0.10351091322516104, 1.1806912433349492, -0.37050768303034354, 0.6630043090987613},
      {0.4744387880172897, -0.5570112286887949, -0.7161035737384022, -1.1335306709433166},
      {0.5962132582611355, -0.2592582100664753, -0.7881722387436578, -0.17594377423471774},
      {0.7821716745216166, 0.08705367560514793, -0.5591858975379329, -0.4848696424301074},
      {0.9605351254093311, -0.451475480184827, -0.11660954950233388, -0.7717435416847551}},
    {3.067147010996607, 3.3107083689028034, 1.950531572541662, 0.8477544488522444}}};
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    Eigen::MatrixXd q(static_cast<Eigen::Index>(c.q.size()), 4);
    for (std::size_t i = 0; i < c.q.size(); ++i) {
      for (int j = 0; j < 4; ++j) q(static_cast<Eigen::Index>(i), j) = c.q[i][static_cast<std::size_t>(j)];
    }
    eng::Problem p{eng::JointPath::fit(c.s, q), nullptr, {}, 0.0, 0.0};
    p.limits.velocity = Eigen::Map<const Eigen::VectorXd>(c.velocity.data(), 4);
    eng::SolveOptions o;
    o.method = eng::Method::kReachability;
    o.grid_points = c.grid;
    const eng::SolveResult r = eng::solve_reachability(p, o);
    ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << r.message;
    ASSERT_TRUE(r.limit_check.has_value());
    const auto samples = optrack::test::sample_excess(p, eng::sample_trajectory(p, r.profile, 0.0005));
    EXPECT_LE(samples.relative, 1e-3) << samples.where;
    // The check names what the samples show, to its measured shortfall (bench/check_bench.cpp).
    EXPECT_GE(r.limit_check->relative, samples.relative - 3e-5) << samples.where;
  }
}

// --- extreme limits, the refinement's bound, cancellation -------------------------------------

TEST(Reachability, AbsurdlyLargeLimitsKeepTheGridAndTheOptimum) {
  // Braking with 1 and accelerating with up to 1e308 (and the other way round): the optimum
  // T = sqrt(2 (a + b) / (a b)) (solver_cases_test.cpp) on the default grid, without a
  // refinement. The end node's bounds were relaxed by 1e-12 of the larger bound: with 1e30
  // the end could brake with -1e18, x rose to 1e12, and the refinement split every interval
  // 64-fold (2000 -> 102,706 -> 6.1 million nodes) until the memory ran out.
  for (const double big : {1e15, 1e20, 1e30, 1e100, 1e308}) {
    for (const bool accelerate_fast : {true, false}) {
      const double a = accelerate_fast ? big : 1.0, b = accelerate_fast ? 1.0 : big;
      const auto p = torque_problem(1.0, optrack::test::unit_inertia(), -b, a);
      char name[64];
      std::snprintf(name, sizeof name, "a %g, b %g", a, b);
      SCOPED_TRACE(name);
      const eng::SolveResult r = solve_on(p, 0);
      ASSERT_EQ(r.status, eng::SolveStatus::kOptimal) << r.message;
      // sqrt(2 (a + b) / (a b)) written so that it does not overflow at 1e308.
      EXPECT_NEAR(r.traverse_time_s / std::sqrt(2.0 * (1.0 / a + 1.0 / b)), 1.0, 1e-6);
      EXPECT_LE(r.limit_check->at_nodes, 1e-9);
      EXPECT_EQ(r.profile.s.size(), 2000u) << r.stats.detail;
    }
  }
}

namespace {
// Pure inertia for the rows, but inverse dynamics with an extra torque of 0.5 on
// q in [0.25, 0.26], where the optimum accelerates at the limit: a profile the dense check
// finds 50 % over the limit there however fine the grid, so that every refinement round
// splits every interval there 64-fold.
class InconsistentModel final : public eng::TorqueModel {
 public:
  int dof() const override { return 1; }
  Eigen::VectorXd inverse_dynamics(const Eigen::VectorXd& q, const Eigen::VectorXd& /*qd*/,
                                   const Eigen::VectorXd& qdd) const override {
    return qdd + Eigen::VectorXd::Constant(1, q[0] >= 0.25 && q[0] <= 0.26 ? 0.5 : 0.0);
  }
  void path_coefficients(const Eigen::VectorXd& /*q*/, const Eigen::VectorXd& fp,
                         const Eigen::VectorXd& /*fpp*/, eng::TorqueCoefficients& out) const override {
    out.a = fp;
    out.b.setZero(1);
    out.c.setZero(1);
    out.d.setZero(1);
  }
  std::unique_ptr<eng::TorqueModel> clone() const override {
    return std::make_unique<InconsistentModel>(*this);
  }
};
}  // namespace

TEST(Reachability, TheRefinementIsBoundedInTheNodesItAdds) {
  // Each round multiplies the bad intervals by 64; the rounds together may add at most
  // max(initial nodes, 50,000) nodes, and the result says it stopped.
  const auto p = torque_problem(1.0, std::make_unique<InconsistentModel>(), -1.0, 1.0);
  for (int points : {0, 200, 60000}) {
    SCOPED_TRACE(points);
    const eng::SolveResult r = solve_on(p, points);
    const std::size_t initial = points == 0 ? 2000 : static_cast<std::size_t>(points);
    EXPECT_EQ(r.status, eng::SolveStatus::kNumericalError);
    EXPECT_NE(r.message.find("refinement stopped"), std::string::npos) << r.message;
    EXPECT_NE(r.stats.detail.find("refinement stopped"), std::string::npos) << r.stats.detail;
    ASSERT_FALSE(r.profile.s.empty());
    EXPECT_GT(r.profile.s.size(), initial);  // at least one round was made
    EXPECT_LE(r.profile.s.size(), initial + std::max<std::size_t>(initial, 50000));
    ASSERT_TRUE(r.limit_check.has_value());
    EXPECT_NEAR(r.limit_check->relative, 0.5, 1e-6);
  }
}

TEST(Reachability, ProgressIsReportedAndFalseCancels) {
  // The callback is asked after every pass and every check (R1 refines once, R2 with viscous
  // friction takes several linearisation passes): fractions in [0, 1], never decreasing; a
  // callback that always answers true changes nothing; false at any call ends the solve as
  // cancelled, through engine::solve too (the server's job runner passes its cancellation).
  const optrack::test::ReferenceProblem friction = optrack::test::r2_with_friction();
  const std::pair<std::string, const eng::Problem*> cases[] = {{"R1", &r1().problem},
                                                               {"R2 + friction", &friction.problem}};
  for (const auto& [name, problem] : cases) {
    SCOPED_TRACE(name);
    const eng::SolveResult plain = solve_on(*problem, 0);
    ASSERT_EQ(plain.status, eng::SolveStatus::kOptimal) << plain.message;
    int calls = 0;
    double last = 0.0;
    eng::SolveOptions options;
    const eng::SolveResult watched =
        eng::solve_reachability(*problem, options, [&](double fraction, int) {
          EXPECT_GE(fraction, last);
          EXPECT_LE(fraction, 1.0);
          last = fraction;
          ++calls;
          return true;
        });
    ASSERT_EQ(watched.status, eng::SolveStatus::kOptimal);
    EXPECT_EQ(watched.traverse_time_s, plain.traverse_time_s);
    EXPECT_EQ(watched.profile.x, plain.profile.x);
    EXPECT_EQ(watched.stats.detail, plain.stats.detail);
    EXPECT_GE(calls, 3);
    for (int stop_at = 1; stop_at <= calls; ++stop_at) {
      int seen = 0;
      const eng::SolveResult r =
          eng::solve(*problem, options, [&](double, int) { return ++seen < stop_at; });
      EXPECT_EQ(r.status, eng::SolveStatus::kCancelled) << stop_at;
      EXPECT_EQ(seen, stop_at);
      EXPECT_NE(r.message.find("cancelled"), std::string::npos) << r.message;
      EXPECT_STREQ(eng::to_string(r.status), "cancelled");
    }
  }
}

// --- infeasible, unsupported and rejected problems -------------------------------------------

namespace {
// Pure inertia, but from q = 0.5 on one path coefficient is not finite: b infinite, or c NaN
// (which makes the row's bounds NaN), as a broken user model could make them.
class NonFiniteModel final : public eng::TorqueModel {
 public:
  explicit NonFiniteModel(bool nan_c) : nan_c_(nan_c) {}
  int dof() const override { return 1; }
  Eigen::VectorXd inverse_dynamics(const Eigen::VectorXd& /*q*/, const Eigen::VectorXd& /*qd*/,
                                   const Eigen::VectorXd& qdd) const override {
    return qdd;
  }
  void path_coefficients(const Eigen::VectorXd& q, const Eigen::VectorXd& fp,
                         const Eigen::VectorXd& /*fpp*/, eng::TorqueCoefficients& out) const override {
    const bool broken = q[0] >= 0.5;
    out.a = fp;
    out.b = Eigen::VectorXd::Constant(1, broken && !nan_c_ ? std::numeric_limits<double>::infinity() : 0.0);
    out.c = Eigen::VectorXd::Constant(1, broken && nan_c_ ? std::numeric_limits<double>::quiet_NaN() : 0.0);
    out.d.setZero(1);
  }
  std::unique_ptr<eng::TorqueModel> clone() const override {
    return std::make_unique<NonFiniteModel>(*this);
  }

 private:
  bool nan_c_;
};
}  // namespace

TEST(Reachability, NonFiniteRowsAreANumericalErrorNamingWhere) {
  for (const bool nan_c : {false, true}) {
    SCOPED_TRACE(nan_c ? "NaN c" : "infinite b");
    const auto p = torque_problem(1.0, std::make_unique<NonFiniteModel>(nan_c), -1.0, 1.0);
    const eng::SolveResult r = solve_on(p, 200);
    EXPECT_EQ(r.status, eng::SolveStatus::kNumericalError);
    EXPECT_NE(r.message.find("non-finite constraint coefficient (joint 0, torque row) at s = 0.5"),
              std::string::npos)
        << r.message;
  }
}

TEST(Reachability, GravityAboveTorqueLimitIsInfeasible) {
  // Pendulum with mgl = 2 > tau_m = 1 lifted to q = pi/2: the potential energy needed (2)
  // exceeds the work the motor can do (pi/2), and beyond sin q = 1/2 it cannot hold the
  // arm. Must be a status, with the joint and s in the message, never an exception.
  const auto p = torque_problem(std::numbers::pi / 2,
                                std::make_unique<optrack::test::PendulumModel>(1.0, 2.0), -1.0, 1.0);
  for (int points : {0, 100, 20000}) {
    const eng::SolveResult r = solve_on(p, points);
    EXPECT_EQ(r.status, eng::SolveStatus::kInfeasible);
    EXPECT_NE(r.message.find("joint 0"), std::string::npos) << r.message;
    // The stretch where rest is inadmissible starts at sin q = 1/2, s = 1/3.
    EXPECT_NE(r.message.find("s in [0.3"), std::string::npos) << r.message;
    EXPECT_NE(r.message.find("torque_max"), std::string::npos) << r.message;
  }
  // Static torque 2 sin(q) ~ 2 > 1 already at s = 0 (q from pi/2 to pi/2 + 0.1): not
  // even the start is admissible.
  auto shifted = torque_problem(0.1, std::make_unique<optrack::test::PendulumModel>(1.0, 2.0),
                                -1.0, 1.0);
  Eigen::MatrixXd q(11, 1);
  for (int i = 0; i <= 10; ++i) q(i, 0) = std::numbers::pi / 2 + 0.1 * i / 10.0;
  shifted.path = eng::JointPath::fit({}, q);
  const eng::SolveResult r = solve_on(shifted, 0);
  EXPECT_EQ(r.status, eng::SolveStatus::kInfeasible);
  EXPECT_NE(r.message.find("joint 0"), std::string::npos) << r.message;
}

TEST(Reachability, TooFastStartIsInfeasible) {
  auto p = torque_problem(1.0, optrack::test::unit_inertia(), -1.0, 1.0);
  p.sdot_start = 10.0;  // cannot brake to rest within L = 1 (needs v^2 / 2 = 50)
  const eng::SolveResult r = solve_on(p, 0);
  EXPECT_EQ(r.status, eng::SolveStatus::kInfeasible);
  EXPECT_NE(r.message.find("sdot_start"), std::string::npos) << r.message;
}

TEST(Reachability, DerivativeWeightingIsUnsupported) {
  const auto p = torque_problem(1.0, optrack::test::unit_inertia(), -1.0, 1.0);
  eng::SolveOptions weighted;
  weighted.derivative_weight = 1e-3;
  const eng::SolveResult r = eng::solve_reachability(p, weighted);
  EXPECT_EQ(r.status, eng::SolveStatus::kUnsupported);
  EXPECT_EQ(r.method, eng::Method::kReachability);
  EXPECT_NE(r.message.find("use collocation"), std::string::npos) << r.message;
  EXPECT_STREQ(eng::to_string(r.status), "unsupported");
}

TEST(Reachability, LargeRowArraysAreAlignedForHugePagesAndKeepTheirContents) {
  // Row arrays of 2 MiB and more come from their own mapping, 2 MiB aligned (so the kernel can
  // back them with huge pages); smaller ones from the heap. Both behave as vectors: growth
  // across the threshold keeps every element, and the memory goes back when they go.
  eng::internal::RowArray rows;
  const std::size_t big = 3 * eng::internal::kHugePageBytes / sizeof(eng::internal::NodeRow) + 7;
  for (std::size_t i = 0; i < big; ++i) rows.push_back({double(i), 1.0, 2.0, -3.0, 4.0});
  EXPECT_EQ(reinterpret_cast<std::uintptr_t>(rows.data()) % eng::internal::kHugePageBytes, 0u);
  for (std::size_t i = 0; i < big; i += 4099) EXPECT_EQ(rows[i].a, double(i));
  EXPECT_EQ(rows.back().a, double(big - 1));
  eng::internal::RowArray copy = rows;
  EXPECT_EQ(copy[big / 2].a, double(big / 2));
  rows.clear();
  rows.shrink_to_fit();
  eng::internal::RowArray small(10);
  EXPECT_EQ(small.size(), 10u);
  EXPECT_EQ(copy.size(), big);
}

TEST(Reachability, BrokenContractsThrow) {
  auto no_model = torque_problem(1.0, nullptr, -1.0, 1.0);
  EXPECT_THROW(solve_on(no_model, 0), std::invalid_argument);
  const auto p = torque_problem(1.0, optrack::test::unit_inertia(), -1.0, 1.0);
  EXPECT_THROW(solve_on(p, 2), std::invalid_argument);
  EXPECT_THROW(solve_on(p, -5), std::invalid_argument);
  auto negative = torque_problem(1.0, optrack::test::unit_inertia(), -1.0, 1.0);
  negative.sdot_end = -1.0;
  EXPECT_THROW(solve_on(negative, 0), std::invalid_argument);
}

TEST(SpeedProfile, StatesAtGivesStateAtsBits) {
  // states_at (the dense limit check's states of an interval's points, its curvature computed
  // once) gives state_at's values to the bit, the clamped ends and the node included.
  for (const eng::ProfileSegment seg : {eng::ProfileSegment{0.1, 0.01, 4.0, -3.0, 3.9, -7.0, 0.5},
                                        eng::ProfileSegment{0.0, 0.002, 0.0, 2.5, 0.0101, 2.55, 0.0},
                                        eng::ProfileSegment{0.3, 0.05, 1.0, 1e-3, 1.0, 1e-3, 0.0}}) {
    std::vector<double> sigma = {-1.0, 0.0, seg.h / 24.0, seg.h / 3.0, 0.5 * seg.h, seg.h * 2.0 / 3.0,
                                 seg.h - seg.h / 24.0, seg.h, 2.0 * seg.h};
    std::vector<eng::SegmentState> many(sigma.size());
    eng::states_at(seg, sigma.data(), static_cast<int>(sigma.size()), many.data());
    for (std::size_t k = 0; k < sigma.size(); ++k) {
      const eng::SegmentState one = eng::state_at(seg, sigma[k]);
      EXPECT_EQ(std::memcmp(&one, &many[k], sizeof one), 0) << k;
    }
  }
}
