// One hash of every bit the dense limit check (engine/limit_check.hpp) and the path's
// evaluation (engine/path.hpp) return, over many problems and profiles: run it on two builds
// and compare the lines, to show that a faster check or evaluation gives the same results to the
// bit (docs/performance.md §4.4). Problems: the benchmarks' small job (2 joints, constant
// coupled inertia), R1, R2, R2 with viscous friction, the property test's random 3-joint arms
// (position-dependent model), coarsely sampled paths with velocity and acceleration limits, a
// velocity-reference problem (control limits); profiles: reachability's at several grids, the
// same scaled (excesses), with random speed noise, and read as linear_x; checks at 1, 2, 3, 4, 8
// and 64 points per interval, with the per-interval overload and with reuse of every third
// interval. Prints one hash per group and one over all.
//
// Usage: optrack_check_bits [--trials N] (default 40)
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "optrack/engine/limit_check.hpp"
#include "optrack/engine/path.hpp"
#include "optrack/engine/solve.hpp"
#include "optrack/engine/speed_profile.hpp"
#include "optrack/engine/torque_model.hpp"
#include "random_problems.hpp"
#include "reference_problem.hpp"

namespace {

namespace eng = optrack::engine;

struct Hash {
  std::uint64_t h = 1469598103934665603ULL;
  void bytes(const void* p, std::size_t n) {
    const auto* c = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) {
      h ^= c[i];
      h *= 1099511628211ULL;
    }
  }
  void d(double v) { bytes(&v, sizeof v); }
  void i(long long v) { bytes(&v, sizeof v); }
};

void add(Hash& h, const eng::LimitExcess& e) {
  h.d(e.relative);
  h.d(e.s);
  h.d(e.t);
  h.d(e.at_nodes);
  h.i(e.points);
  h.i(e.row ? static_cast<int>(e.row->kind) * 1000 + e.row->joint : -1);
}

void add(Hash& h, const eng::IntervalCheck& c) {
  h.d(c.excess);
  h.d(c.end_node);
  h.d(c.worst);
  h.d(c.worst_sigma);
  h.d(c.worst_sdot);
  h.d(c.worst_sddot);
  h.i(c.points);
}

void check_all(Hash& h, const eng::Problem& p, const eng::Profile& profile) {
  for (int k : {1, 2, 3, 4, 8, 64}) {
    eng::LimitCheckOptions o;
    o.per_interval = k;
    std::vector<double> per;
    add(h, eng::check_limits(p, profile, o, &per));
    for (double v : per) h.d(v);
    std::vector<eng::IntervalCheck> iv;
    const eng::LimitExcess full = eng::check_limits(p, profile, o, iv, nullptr);
    add(h, full);
    for (const auto& c : iv) add(h, c);
    std::vector<char> reuse(iv.size(), 0);
    for (std::size_t i = 0; i < reuse.size(); i += 3) reuse[i] = 1;
    add(h, eng::check_limits(p, profile, o, iv, &reuse));
    for (const auto& c : iv) add(h, c);
  }
}

void profiles(Hash& h, const eng::Problem& p, const eng::Profile& base, unsigned seed) {
  check_all(h, p, base);
  eng::Profile scaled = base;
  for (double& x : scaled.x) x *= 1.07;
  for (double& u : scaled.u) u *= 1.07;
  eng::fill_times(scaled);
  check_all(h, p, scaled);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uni(0.8, 1.2);
  eng::Profile noisy = base;
  for (double& x : noisy.x) x *= uni(rng);
  for (double& u : noisy.u) u *= uni(rng);
  eng::fill_times(noisy);
  check_all(h, p, noisy);
  eng::Profile linear = base;
  linear.linear_x = true;
  check_all(h, p, linear);
}

eng::Profile solve_and_hash(Hash& h, const eng::Problem& p, int grid, unsigned seed) {
  eng::SolveOptions o;
  o.method = eng::Method::kReachability;
  o.grid_points = grid;
  const eng::SolveResult r = eng::solve_reachability(p, o);
  h.i(static_cast<int>(r.status));
  if (r.status != eng::SolveStatus::kOptimal) return {};
  for (double v : r.profile.s) h.d(v);
  for (double v : r.profile.x) h.d(v);
  for (double v : r.profile.u) h.d(v);
  for (double v : r.profile.t) h.d(v);
  if (r.limit_check) add(h, *r.limit_check);
  profiles(h, p, r.profile, seed);
  return r.profile;
}

void evaluate_all(Hash& h, const eng::JointPath& path, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uni(-0.01, 1.01);
  eng::PathPoint pt;
  for (int i = 0; i < 3000; ++i) {
    // Mostly increasing runs (the interval hint) and random jumps.
    const double s = i % 7 == 0 ? uni(rng) : (i % 1000) / 999.0;
    const int der = i % 3 == 0 ? 2 : 3;
    const bool pos = i % 5 != 0;
    pt.d3.setConstant(path.dof(), 0.0);
    if (!pos) pt.q.setConstant(path.dof(), 0.0);
    path.evaluate(s, pt, der, pos);
    for (int j = 0; j < path.dof(); ++j) {
      h.d(pt.q[j]);
      h.d(pt.d1[j]);
      h.d(pt.d2[j]);
      h.d(pt.d3[j]);
    }
  }
}

eng::Problem small_job() {
  Eigen::MatrixXd q(60, 2);
  for (int i = 0; i < 60; ++i) {
    const double s = i / 59.0;
    q(i, 0) = 0.5 * std::sin(3 * s);
    q(i, 1) = s - 0.2 * s * s;
  }
  Eigen::MatrixXd m(2, 2);
  m << 1, 0.1, 0.1, 0.5;
  eng::Problem p{eng::JointPath::fit({}, q), std::make_unique<eng::ConstantModel>(m, Eigen::MatrixXd::Zero(2, 2)),
                 {}, 0.0, 0.0};
  p.limits.torque_min = Eigen::Vector2d(-2, -1);
  p.limits.torque_max = Eigen::Vector2d(2, 1.5);
  return p;
}

eng::Problem sampled_problem(int trial) {
  std::mt19937 rng(static_cast<unsigned>(1000 + trial));
  const auto uniform = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
  const int n = std::uniform_int_distribution<int>(1, 5)(rng);
  const std::array<int, 4> counts = {6, 10, 30, 200};
  const int samples = counts[static_cast<std::size_t>(trial) % counts.size()];
  Eigen::MatrixXd q(samples, n);
  std::vector<double> s(static_cast<std::size_t>(samples));
  std::vector<double> amp(static_cast<std::size_t>(n)), fr(static_cast<std::size_t>(n));
  for (int j = 0; j < n; ++j) {
    amp[static_cast<std::size_t>(j)] = uniform(-1, 1);
    fr[static_cast<std::size_t>(j)] = uniform(1, 6);
  }
  for (int i = 0; i < samples; ++i) {
    const double x = std::pow(static_cast<double>(i) / (samples - 1), trial % 2 ? 1.0 : 1.3);
    s[static_cast<std::size_t>(i)] = x;
    for (int j = 0; j < n; ++j) {
      const double wave = amp[static_cast<std::size_t>(j)] * std::sin(M_PI * fr[static_cast<std::size_t>(j)] * x);
      q(i, j) = j == 0 ? x + 0.1 * wave : wave;
    }
  }
  eng::PathFitOptions fit;
  if (trial % 3 == 2) fit.smoothing = 1e-9;
  eng::Problem p{eng::JointPath::fit(s, q, fit), nullptr, {}, 0.0, 0.0};
  Eigen::VectorXd v(n), a(n);
  for (int j = 0; j < n; ++j) v[j] = uniform(0.5, 4.0);
  for (int j = 0; j < n; ++j) a[j] = uniform(2.0, 50.0);
  p.limits.velocity = v;
  if (trial % 4 != 3) p.limits.acceleration = a;
  if (trial % 5 == 1) p.limits.velocity_scale = 0.8;
  return p;
}

// Velocity reference: the control model's bounds beside torque limits of the robot's model.
eng::Problem velocity_reference(int trial, bool both) {
  eng::Problem p = optrack::test::random_problem(trial);
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(3, 3), d = Eigen::MatrixXd::Zero(3, 3);
  m.diagonal() << 0.02, 0.03, 0.025;
  d.diagonal() << 1.0, 1.0, 1.0;
  p.control = eng::ControlSignal::kVelocityReference;
  p.control_model = std::make_unique<eng::ConstantModel>(m, d);
  p.limits.control_max = Eigen::Vector3d(2.5, 3.5, 4.5);
  if (both) p.limits.control_min = Eigen::Vector3d(-2.5, -3.5 + 0.5 * (trial % 2), -4.5);
  return p;
}

}  // namespace

int main(int argc, char** argv) {
  int trials = 40;
  for (int i = 1; i + 1 < argc; ++i) {
    if (std::strcmp(argv[i], "--trials") == 0) trials = std::max(1, std::atoi(argv[++i]));
  }
  Hash all;
  const auto report = [&](const char* name, const Hash& h) {
    std::printf("%-20s %016llx\n", name, static_cast<unsigned long long>(h.h));
    all.bytes(&h.h, sizeof h.h);
  };
  {
    Hash h;
    const eng::Problem p = small_job();
    evaluate_all(h, p.path, 1);
    for (int g : {100, 1000, 2000}) solve_and_hash(h, p, g, 2);
    report("small job", h);
  }
  {
    Hash h;
    for (const char* name : {"R1", "R2"}) {
      const auto ref = optrack::test::load_reference(name);
      evaluate_all(h, ref.problem.path, 3);
      for (int g : {100, 1000}) solve_and_hash(h, ref.problem, g, 4);
    }
    const auto fr = optrack::test::r2_with_friction();
    for (int g : {100, 1000}) solve_and_hash(h, fr.problem, g, 5);
    report("R1, R2, R2+friction", h);
  }
  {
    Hash h;
    for (int t = 0; t < trials; ++t) {
      const eng::Problem p = optrack::test::random_problem(t);
      evaluate_all(h, p.path, 10u + static_cast<unsigned>(t));
      solve_and_hash(h, p, t % 2 ? 137 : 500, 100u + static_cast<unsigned>(t));
    }
    report("random arms", h);
  }
  {
    Hash h;
    for (int t = 0; t < trials; ++t) {
      const eng::Problem p = sampled_problem(t);
      evaluate_all(h, p.path, 200u + static_cast<unsigned>(t));
      const std::array<int, 5> grids = {10, 20, 50, 100, 2000};
      solve_and_hash(h, p, grids[static_cast<std::size_t>(t) % grids.size()], 300u + static_cast<unsigned>(t));
    }
    report("sampled paths", h);
  }
  {
    Hash h;
    for (int t = 0; t < std::max(1, trials / 4); ++t) {
      const eng::Problem p = velocity_reference(t, true);
      const eng::Profile profile = solve_and_hash(h, p, 300, 400u + static_cast<unsigned>(t));
      if (profile.s.size() < 2) continue;
      profiles(h, velocity_reference(t, false), profile, 500u + static_cast<unsigned>(t));  // upper bounds only
    }
    report("velocity reference", h);
  }
  report("all", all);
  return 0;
}
