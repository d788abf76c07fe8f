// How much the dense limit check (engine/limit_check.hpp, docs/method.md §2.7) can miss: the
// check as the solvers run it against the same check with 64 points per interval, on the
// profiles reachability serves for the reference problems (R1, R2, R2 with viscous friction) and
// for the seeded random problems of the property test (tests/engine/random_problems.hpp) on
// several grids. Per check density: the largest shortfall (dense excess minus the check's) and
// the largest dense excess among profiles the check passed (at most the refinement target
// 5e-4), which must stay below the guarantee between samples, 1e-3.
//
// Usage: optrack_check_bench [--trials N] (default 200)
#include <algorithm>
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
    if (miss > 1e-5) {
      std::printf("%s: %d per interval found %.3e at s %.6f, 64 found %.3e at s %.6f\n", label.c_str(), d.per_interval,
                  c.relative, c.s, truth, t.s);
    }
  }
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
  std::printf("%d optimal profiles; against the check with 64 points per interval:\n", solves);
  for (const Density& d : densities) {
    std::printf("  %d per interval: largest shortfall %.3e, largest dense excess where it passed %.3e, "
                "%.1f points per profile\n",
                d.per_interval, d.shortfall, d.passed_worst,
                static_cast<double>(d.points) / std::max(1, solves));
  }
  return 0;
}
