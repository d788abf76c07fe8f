// How much the dense limit check (engine/limit_check.hpp, docs/method.md §2.7) can miss: the
// check as the solvers run it against the same check with 64 points per interval, on the
// profiles reachability serves for the reference problems (R1, R2, R2 with viscous friction),
// for the seeded random problems of the property test (tests/engine/random_problems.hpp) on
// several grids, and for coarsely sampled random paths at coarse grids (sampled_problem). Per
// check density: the largest shortfall (dense excess minus the check's) and the largest dense
// excess among profiles the check passed (at most the refinement target 5e-4), which must stay
// below the guarantee between samples, 1e-3.
//
// Usage: optrack_check_bench [--trials N] (default 200)
//        CHECK_BENCH_DETAIL=1 optrack_check_bench ...  (also the interval of every miss > 1e-3)
#include <algorithm>
#include <array>
#include <random>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "optrack/engine/limit_check.hpp"
#include "optrack/engine/solve.hpp"
#include "random_problems.hpp"
#include "reference_problem.hpp"

namespace {

namespace eng = optrack::engine;

struct Density {
  int per_interval;
  double shortfall = 0.0;      // largest dense - check
  double passed_worst = -1.0;  // largest dense excess where check <= 5e-4
  long long points = 0;
};

void compare(const eng::Problem& p, const eng::Profile& profile, std::vector<Density>& out,
             const std::string& label) {
  eng::LimitCheckOptions dense;
  dense.per_interval = 64;
  const eng::LimitExcess t = eng::check_limits(p, profile, dense);
  const double truth = t.relative;
  for (Density& d : out) {
    eng::LimitCheckOptions o;
    o.per_interval = d.per_interval;
    const eng::LimitExcess c = eng::check_limits(p, profile, o);
    d.points += c.points;
    const double miss = truth - c.relative;
    if (miss > d.shortfall) d.shortfall = miss;
    if (c.relative <= 5e-4) d.passed_worst = std::max(d.passed_worst, truth);
    if (miss > 1e-3 && std::getenv("CHECK_BENCH_DETAIL")) {
      const auto it = std::upper_bound(profile.s.begin(), profile.s.end(), t.s);
      const std::size_t i = static_cast<std::size_t>(it - profile.s.begin()) - 1;
      int inside = 0;
      for (double k : p.path.knots()) inside += k > profile.s[i] && k < profile.s[i + 1];
      std::printf("  interval %zu of %zu: s %.6f..%.6f, x %.6g..%.6g, u %.6g..%.6g, %d knots inside\n", i,
                  profile.s.size() - 1, profile.s[i], profile.s[i + 1], profile.x[i], profile.x[i + 1],
                  profile.u[i], profile.u[i + 1], inside);
    }
    if (miss > 1e-5) {
      std::printf("%s: %d per interval found %.3e at s %.6f, 64 found %.3e at s %.6f\n", label.c_str(), d.per_interval,
                  c.relative, c.s, truth, t.s);
    }
  }
}

// Coarsely sampled paths at coarse grids, after an outside check's generator: 2-4 joints, 6 to
// 200 samples of sums of sines, velocity limits and most often acceleration limits, 10 to 2000
// grid points (intervals that span several pieces of the spline).
eng::Problem sampled_problem(int trial, int& grid) {
  std::mt19937 rng(static_cast<unsigned>(1000 + trial));
  const auto uniform = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
  const auto pick = [&](std::initializer_list<int> v) {
    return *(v.begin() + std::uniform_int_distribution<int>(0, static_cast<int>(v.size()) - 1)(rng));
  };
  const int n = std::uniform_int_distribution<int>(2, 4)(rng);
  const int samples = pick({6, 10, 30, 200});
  std::vector<std::array<double, 6>> terms(static_cast<std::size_t>(n));
  for (auto& t : terms) {
    t = {uniform(-1, 1), static_cast<double>(std::uniform_int_distribution<int>(1, 6)(rng)), uniform(0, 6.3),
         uniform(-1, 1), static_cast<double>(std::uniform_int_distribution<int>(1, 6)(rng)), uniform(0, 6.3)};
  }
  Eigen::MatrixXd q(samples, n);
  std::vector<double> s(static_cast<std::size_t>(samples));
  for (int i = 0; i < samples; ++i) {
    const double x = static_cast<double>(i) / (samples - 1);
    s[static_cast<std::size_t>(i)] = x;
    for (int j = 0; j < n; ++j) {
      const auto& t = terms[static_cast<std::size_t>(j)];
      const double wave = t[0] * std::sin(M_PI * t[1] * x + t[2]) + t[3] * std::sin(M_PI * t[4] * x + t[5]);
      q(i, j) = j == 0 ? x + 0.1 * wave : wave;
    }
  }
  eng::Problem p{eng::JointPath::fit(s, q), nullptr, {}, 0.0, 0.0};
  Eigen::VectorXd v(n), a(n);
  for (int j = 0; j < n; ++j) v[j] = uniform(0.5, 4.0);
  for (int j = 0; j < n; ++j) a[j] = uniform(2.0, 50.0);
  p.limits.velocity = v;
  if (uniform(0, 1) < 0.7) p.limits.acceleration = a;
  grid = pick({10, 20, 50, 100, 2000});
  return p;
}

}  // namespace

int main(int argc, char** argv) {
  int trials = 200;
  for (int i = 1; i + 1 < argc; ++i) {
    if (std::strcmp(argv[i], "--trials") == 0) trials = std::max(1, std::atoi(argv[++i]));
  }
  std::vector<Density> densities = {{2}, {3}, {4}, {8}};
  int solves = 0;
  const auto run = [&](const eng::Problem& p, const std::string& name, int grid) {
    eng::SolveOptions o;
    o.method = eng::Method::kReachability;
    o.grid_points = grid;
    const eng::SolveResult r = eng::solve_reachability(p, o);
    if (r.status != eng::SolveStatus::kOptimal) return;
    ++solves;
    compare(p, r.profile, densities, name + " grid " + std::to_string(grid));
  };
  for (const char* name : {"R1", "R2"}) {
    const auto ref = optrack::test::load_reference(name);
    for (int g : {100, 250, 500, 1000, 2000, 5000}) run(ref.problem, name, g);
  }
  {
    const auto ref = optrack::test::r2_with_friction();
    for (int g : {100, 250, 500, 1000, 2000, 5000}) run(ref.problem, "R2 + friction", g);
  }
  for (int trial = 0; trial < trials; ++trial) {
    const eng::Problem p = optrack::test::random_problem(trial);
    for (int g : {50, 137, 500, 2000}) run(p, "trial " + std::to_string(trial), g);
  }
  for (int trial = 0; trial < trials; ++trial) {
    int grid = 0;
    const eng::Problem p = sampled_problem(trial, grid);
    run(p, "sampled " + std::to_string(trial), grid);
  }
  std::printf("%d optimal profiles; against the check with 64 points per interval:\n", solves);
  for (const Density& d : densities) {
    std::printf("  %d per interval: largest shortfall %.3e, largest dense excess where it passed %.3e, "
                "%.1f points per profile\n",
                d.per_interval, d.shortfall, d.passed_worst,
                static_cast<double>(d.points) / std::max(1, solves));
  }
  return 0;
}
