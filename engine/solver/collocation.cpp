// Radau IIA direct collocation of the time-optimal path-parameterisation problem, solved by
// Ipopt 3.11 (docs/method.md §2.3-§2.5). The transcription and its exact derivatives live in
// radau_transcription.cpp; this file adapts it to Ipopt, builds the warm start, serialises
// Ipopt lifecycles and turns the result into a SolveResult.
//
// Choices (why):
// - Grid: options.grid_points element boundaries (elements = grid_points - 1); default
//   kDefaultGridPoints, see there.
// - Objective: the exact time of the piecewise-linear x through all 3N+1 state nodes,
//   sum 2 ds/(sqrt(x_a) + sqrt(x_b)), with x(0), x(1) as constants (docs/method.md §2.3):
//   Radau quadrature of 1/sqrt(x) would evaluate 1/sqrt(0) at s = 1.
// - Viscous friction: exact, through w = sqrt(x) (see radau_transcription.hpp).
// - Derivative weighting (paper §6.2, docs/method.md §2.5):
//   rho * sum (u_{k+1} - u_k)^2 / ds_k over consecutive collocation points, across element
//   boundaries (DerivativeWeighting::kPathAcceleration), or the control signal's squared rate
//   per unit time with the pure optimum's time steps (kControlRate, radau_transcription.hpp).
//   pure_time_s (rho > 0 only): reachability's time when reachability solved the
//   problem (it takes every pure problem, and is as accurate; pure_time_method says so);
//   otherwise the pure collocation problem is solved first on the same grid, and its
//   solution warm-starts the weighted one.
// - Warm start: reachability's profile interpolated onto the nodes; if it fails, a slow
//   smooth profile.
// - The served profile (docs/method.md §2.3, "Served representation"): the collocation's
//   rows hold only at its collocation points, and its x is a cubic per element, not the
//   served representation (u linear between nodes). The solution is converted by the nodal
//   reachability passes on the collocation's state nodes and reachability's default graded
//   grid, with x capped by the collocation's own x(s): the largest served profile under the
//   collocation's that holds every row at every node. Where the collocation holds its rows between the points too, the two agree to
//   O(h²); where it does not (chattering at bang-bang switches), the served profile is
//   slower. Then the same dense check and refinement as reachability.
// - Reported times are always those of the served profile, never Ipopt's objective (which
//   also contains the weighting).
// - Only an optimal solve (Solve_Succeeded / Solved_To_Acceptable_Level) fills the profile;
//   every other outcome returns its status, Ipopt's text in stats.detail and an empty
//   profile, because a non-converged interior-point iterate violates the torque limits.

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "ipopt_guard.hpp"
#include "ipopt_module.hpp"
#include "nodal_reachability.hpp"
#include "optrack/engine/constraints.hpp"
#include "optrack/engine/module_loader.hpp"
#include "optrack/engine/solve.hpp"
#include "radau_transcription.hpp"

namespace optrack::engine {

namespace internal {
std::mutex& ipopt_lifecycle_mutex() {
  static std::mutex mutex;
  return mutex;
}
}  // namespace internal

namespace {

using internal::RadauTranscription;

// Default grid: 201 element boundaries = 200 elements (16 of them the graded end elements, and
// two more per zero-inertia point) = 601+ state nodes. Measured (the served profile,
// tests/engine/solver_cases_test.cpp, bench/collocation_bench.cpp): the analytic cases of
// docs/method.md §3.1 within 2.6e-6 of their exact times (trapezoid the worst), R1 3.6e-5, R2
// 2.1e-5 and R2 with friction 1.5e-5 above (requirements 1e-5 / 1e-4); cost grows linearly
// with the grid.
constexpr int kDefaultGridPoints = 201;
// With derivative weighting u is smooth and the served profile is computed on reachability's
// fine grid under the collocation's x (see the top of this file), so half the elements do:
// 101 points. Measured on R2 (with the zero-inertia boundaries left out, below): T moved by
// -3.0e-5 (rho 1e-4) and +1.3e-5 (rho 1e-3) against 201 points, and the solve took 0.4 times
// as long.
constexpr int kWeightedDefaultGridPoints = 101;
constexpr int kMaxGradingDepth = 8;

// Element boundaries: uniform, except that the `depth` elements nearest each end halve in
// length towards it (h/2, h/4, ..., h/2^depth). Near a rest end x = a t + b t^2 (t: distance
// to the end), and with viscous friction x = a t + b t^{3/2} (x' = 2(tau - d sqrt(x))/a);
// 1/sqrt(x) amplifies the chord error of the segment time there, to O(h^1.5) and O(h)
// respectively instead of O(h^2). Measured on the viscous case of docs/method.md §3.1 with 200
// elements: 6.2e-5 uniform, 7.9e-7 graded; R2: 3.9e-5 uniform, 7.1e-6 graded. The graded
// elements cost 2*depth extra elements (depth = elements/16, at most 8).
std::vector<double> graded_mesh(int elements, int depth) {
  depth = std::clamp(depth, 0, (elements - 1) / 2);
  std::vector<double> size(elements, 1.0);
  for (int i = 0; i < depth; ++i) {
    size[i] = size[elements - 1 - i] = std::ldexp(1.0, -(depth - i));
  }
  double total = 0.0;
  for (double v : size) total += v;
  std::vector<double> b(elements + 1, 0.0);
  for (int e = 0; e < elements; ++e) b[e + 1] = b[e] + size[e] / total;
  b[elements] = 1.0;
  return b;
}

// --- progress ---------------------------------------------------------------------------

// Maps one solve's barrier parameter onto [lo, hi] of the caller's progress: mu falls from
// mu_init towards tol over an interior-point solve, so log(mu_init/mu)/log(mu_init/tol) is a
// usable, cheap progress estimate. It is kept monotone because the adaptive mu strategy may
// raise mu again.
struct ProgressWindow {
  const ProgressFn* fn = nullptr;
  double lo = 0.0;
  double hi = 1.0;
  int iteration_offset = 0;
};

constexpr double kMuInit = 0.1;  // Ipopt's default mu_init

// --- one Ipopt solve ----------------------------------------------------------------------

using NlpRun = internal::IpoptRun;

// The transcription as the Ipopt module sees it (ipopt_module.hpp).
class TranscriptionNlp final : public internal::NlpEvaluator {
 public:
  TranscriptionNlp(const RadauTranscription& tr, const std::vector<double>& z0, double x_scale,
                   double tol, const ProgressWindow& window)
      : tr_(tr), z0_(z0), x_scale_(x_scale), tol_(tol), window_(window) {}
  int num_variables() const override { return tr_.num_variables(); }
  int num_constraints() const override { return tr_.num_constraints(); }
  const std::vector<internal::SparseIndex>& jacobian_structure() const override { return tr_.jacobian_structure(); }
  const std::vector<internal::SparseIndex>& hessian_structure() const override { return tr_.hessian_structure(); }
  void bounds(double* z_lower, double* z_upper, double* g_lower, double* g_upper) const override {
    tr_.bounds(z_lower, z_upper, g_lower, g_upper);
  }
  void scaling(double* z_scale, double* g_scale) const override { tr_.scaling(x_scale_, z_scale, g_scale); }
  const std::vector<double>& starting_point() const override { return z0_; }
  bool objective(const double* z, double& f) const override { return tr_.objective(z, f); }
  bool gradient(const double* z, double* grad) const override { return tr_.gradient(z, grad); }
  void constraints(const double* z, double* g) const override { tr_.constraints(z, g); }
  void jacobian(const double* z, double* values) const override { tr_.jacobian(z, values); }
  bool hessian(const double* z, double obj_factor, const double* lambda, double* values) const override {
    return tr_.hessian(z, obj_factor, lambda, values);
  }
  // Progress and cancellation (API.md: cancellation through the progress callback).
  bool iteration(int iter, double mu) override {
    if (window_.fn == nullptr || !*window_.fn) return true;
    const double done = std::log(kMuInit / mu) / std::log(kMuInit / tol_);
    fraction_ = std::max(fraction_, std::clamp(done, 0.0, 1.0));
    return (*window_.fn)(window_.lo + (window_.hi - window_.lo) * fraction_, window_.iteration_offset + iter);
  }

 private:
  const RadauTranscription& tr_;
  const std::vector<double>& z0_;
  double x_scale_;
  double tol_;
  ProgressWindow window_;
  double fraction_ = 0.0;
};

// The Ipopt module, loaded once (ipopt_module.hpp, module_loader.hpp). Null, with `error`
// set, when it cannot be loaded.
internal::RunIpoptFn ipopt_module(std::string& error) {
  static std::string load_error;
  static const auto fn = reinterpret_cast<internal::RunIpoptFn>(
      load_module_entry(internal::kIpoptModuleFile, internal::kIpoptModuleEntry, load_error));
  error = load_error;
  return fn;
}

// Runs one complete Ipopt lifecycle under the process-wide lock (ipopt_guard.hpp). The
// progress callback therefore also runs under the lock: it must not start a solve itself.
NlpRun run_ipopt(const RadauTranscription& tr, const std::vector<double>& z0, double x_scale,
                 double obj_scale, const SolveOptions& options, double cpu_budget_s,
                 const ProgressWindow& window) {
  NlpRun run;
  std::string error;
  const internal::RunIpoptFn run_module = ipopt_module(error);
  if (run_module == nullptr) {
    run.status_name = "Ipopt not available (" + error + ")";
    return run;
  }
  internal::IpoptSettings settings;
  settings.tolerance = options.tolerance;
  settings.max_iterations = options.max_iterations;
  settings.max_cpu_time_s = cpu_budget_s;
  settings.obj_scale = obj_scale;
  settings.linear_constraints = !tr.has_w();
  settings.mehrotra = tr.weighted();
  TranscriptionNlp nlp(tr, z0, x_scale, options.tolerance, window);
  std::lock_guard<std::mutex> lock(internal::ipopt_lifecycle_mutex());
  run_module(nlp, settings, run);
  return run;
}

// --- warm start ---------------------------------------------------------------------------

struct WarmStart {
  std::vector<double> s, x, u;  // a profile to interpolate (empty: use the slow fallback)
  SolveStatus reachability_status = SolveStatus::kNumericalError;
  double reachability_time_s = 0.0;
  std::string reachability_message;  // its reason when it is not optimal
};

// progress: only its cancellation (the fraction stays at the start, 0).
WarmStart reachability_warm_start(const Problem& problem, const SolveOptions& options,
                                  const ProgressFn& progress) {
  SolveOptions ro = options;
  ro.method = Method::kReachability;
  ro.grid_points = 0;  // reachability's own default grid; it is cheap
  ro.derivative_weight = 0.0;
  WarmStart ws;
  const ProgressFn at_start = [&progress](double, int round) { return progress(0.0, round); };
  SolveResult r = solve_reachability(problem, ro, progress ? at_start : ProgressFn{});
  ws.reachability_status = r.status;
  ws.reachability_time_s = r.traverse_time_s;
  ws.reachability_message = r.message;
  if (r.status == SolveStatus::kOptimal) {
    ws.s = std::move(r.profile.s);
    ws.x = std::move(r.profile.x);
    ws.u = std::move(r.profile.u);
  }
  return ws;
}

double interpolate(const std::vector<double>& s, const std::vector<double>& v, double at) {
  if (at <= s.front()) return v.front();
  if (at >= s.back()) return v.back();
  const auto it = std::upper_bound(s.begin(), s.end(), at);
  const auto i = static_cast<std::size_t>(it - s.begin());
  const double t = (at - s[i - 1]) / (s[i] - s[i - 1]);
  return v[i - 1] + t * (v[i] - v[i - 1]);
}

// Initial point on the collocation nodes. Without a reachability profile: the slow, smooth
// profile of docs/method.md §2.4, x = 0.05 + 0.8 s (1 - s) [1/s^2], u = x'/2.
std::vector<double> initial_point(const RadauTranscription& tr, const WarmStart& ws) {
  std::vector<double> z(tr.num_variables(), 0.0);
  const int nodes = tr.num_nodes();
  for (int n = 1; n < nodes - 1; ++n) {
    const double s = tr.node_s(n);
    const double x =
        ws.s.empty() ? 0.05 + 0.8 * s * (1.0 - s) : std::max(0.0, interpolate(ws.s, ws.x, s));
    z[tr.x_index(n)] = x;
    if (tr.has_w()) z[tr.w_index(n)] = std::sqrt(x);
  }
  for (int k = 0; k < nodes - 1; ++k) {
    const double s = tr.node_s(k + 1);
    z[tr.u_index(k)] = ws.s.empty() ? 0.4 * (1.0 - 2.0 * s) : interpolate(ws.s, ws.u, s);
  }
  return z;
}

// Scales for Ipopt's user-scaling (docs/method.md §2.4): x and u by the largest x of the start point,
// the objective by its time, so that Ipopt sees O(1) numbers.
void start_scales(const RadauTranscription& tr, const std::vector<double>& z0, double& x_scale,
                  double& obj_scale) {
  x_scale = 0.0;
  for (int n = 1; n < tr.num_nodes() - 1; ++n) x_scale = std::max(x_scale, z0[tr.x_index(n)]);
  if (!(x_scale > 0.0) || !std::isfinite(x_scale)) x_scale = 1.0;
  const double t = tr.segment_time(z0.data());
  obj_scale = (t > 0.0 && std::isfinite(t)) ? 1.0 / t : 1.0;
}

// --- result -------------------------------------------------------------------------------

// The collocation's x(s): per element the cubic through its four state nodes (its start, the
// two interior Radau points and its end), clamped at 0. The cap of the served profile.
//
// Between two state nodes the cubic is an interpolant the NLP never sees: x >= 0 and every
// row hold at the nodes only. On a coarse grid it can fall far below both nodes, even below
// zero, and the cap then stops the served profile there (docs/method.md §2.3, "The served
// profile": an outside check's 3-joint gravity problem at 10 grid points, whose last element's
// cubic through x = 0.87, 1.25, 0.38, 0 crossed zero at s = 0.9815 and came back to 0 at s = 1,
// was served as "infeasible: the speed must be zero near s = 0.981292" although reachability
// and collocation at 12 or more points solve it). So on a stretch between two state nodes where
// the cubic falls below half the chord through them, the cap is the chord. On R1, R2, R2 with
// friction and the IRB140 on R1's path at 10 to 50 and 201 points, and on the Coulomb and
// coupled-inertia test problems at 201, the cubic stays above 0.8 of the chord everywhere:
// their caps, and results, are unchanged.
class CollocationCurve {
 public:
  CollocationCurve(const RadauTranscription& tr, const std::vector<double>& z)
      : boundaries_(tr.elements() + 1), x_(tr.num_nodes()), chord_(tr.num_nodes() - 1, 0) {
    for (int e = 0; e <= tr.elements(); ++e) boundaries_[e] = tr.node_s(3 * e);
    for (int n = 0; n < tr.num_nodes(); ++n) x_[n] = std::max(0.0, tr.node_x(z.data(), n));
    for (int e = 0; e < tr.elements(); ++e) {
      for (int j = 0; j < 3; ++j) chord_[3 * e + j] = cubic_below_half_chord(e, j) ? 1 : 0;
    }
  }
  double operator()(double s) const {
    const auto it = std::upper_bound(boundaries_.begin(), boundaries_.end(), s);
    const int e = std::clamp(static_cast<int>(it - boundaries_.begin()) - 1, 0,
                             static_cast<int>(boundaries_.size()) - 2);
    const double h = boundaries_[e + 1] - boundaries_[e];
    const double t = (s - boundaries_[e]) / h;
    const auto& tau = internal::radau_nodes();
    const int j = t < tau[1] ? 0 : (t < tau[2] ? 1 : 2);
    if (chord_[3 * e + j]) {
      const double w = std::clamp((t - tau[j]) / (tau[j + 1] - tau[j]), 0.0, 1.0);
      return x_[3 * e + j] + w * (x_[3 * e + j + 1] - x_[3 * e + j]);
    }
    return std::max(cubic(e, t), 0.0);
  }
  // The served profile's grid: the collocation's state nodes and reachability's default graded
  // grid (the served representation needs the finer grid for reachability's accuracy).
  static std::vector<double> serving_grid(const RadauTranscription& tr) {
    std::vector<double> s = internal::graded_grid(internal::kReachabilityDefaultGrid);
    for (int n = 0; n < tr.num_nodes(); ++n) s.push_back(tr.node_s(n));
    return internal::merged_grid(std::move(s));
  }

 private:
  // Element e's cubic at t in [0, 1] (Lagrange form through tau = 0, c1, c2, 1).
  double cubic(int e, double t) const {
    const auto& tau = internal::radau_nodes();
    double x = 0.0;
    for (int j = 0; j < 4; ++j) {
      double l = 1.0;
      for (int k = 0; k < 4; ++k) {
        if (k != j) l *= (t - tau[k]) / (tau[j] - tau[k]);
      }
      x += l * x_[3 * e + j];
    }
    return x;
  }
  // Whether element e's cubic falls below half the chord between its nodes j and j + 1
  // anywhere between them. p = cubic - chord / 2 is a cubic in t, x_j / 2 and x_{j+1} / 2 >= 0
  // at the ends, so its minimum below zero can only be at a root of p' inside: p's monomial
  // coefficients from four values, then the quadratic p' = 0 solved exactly.
  bool cubic_below_half_chord(int e, int j) const {
    const auto& tau = internal::radau_nodes();
    const double ta = tau[j], tb = tau[j + 1];
    const double xa = x_[3 * e + j], xb = x_[3 * e + j + 1];
    const auto p = [&](double t) { return cubic(e, t) - 0.5 * (xa + (xb - xa) * (t - ta) / (tb - ta)); };
    // Newton's divided differences of p on tau, expanded to c0 + c1 t + c2 t^2 + c3 t^3.
    std::array<double, 4> d{};
    for (int k = 0; k < 4; ++k) d[k] = p(tau[k]);
    for (int level = 1; level < 4; ++level) {
      for (int k = 3; k >= level; --k) d[k] = (d[k] - d[k - 1]) / (tau[k] - tau[k - level]);
    }
    // p = d0 + d1 t + d2 t (t - c1) + d3 t (t - c1)(t - c2)  (tau[0] = 0)
    const double c1 = tau[1], c2 = tau[2];
    const double k1 = d[1] - d[2] * c1 + d[3] * c1 * c2;
    const double k2 = d[2] - d[3] * (c1 + c2);
    const double k3 = d[3];
    // p'(t) = k1 + 2 k2 t + 3 k3 t^2
    std::array<double, 2> roots{};
    int count = 0;
    if (k3 == 0.0) {
      if (k2 != 0.0) roots[count++] = -k1 / (2.0 * k2);
    } else {
      const double disc = k2 * k2 - 3.0 * k3 * k1;
      if (disc >= 0.0) {
        const double q = -(k2 + std::copysign(std::sqrt(disc), k2));  // stable roots of 3k3 t^2 + 2k2 t + k1
        if (q != 0.0) {
          roots[count++] = q / (3.0 * k3);
          roots[count++] = k1 / q;
        } else {
          roots[count++] = 0.0;
        }
      }
    }
    for (int r = 0; r < count; ++r) {
      if (roots[r] > ta && roots[r] < tb && p(roots[r]) < 0.0) return true;
    }
    return false;
  }

  std::vector<double> boundaries_;
  std::vector<double> x_;
  std::vector<char> chord_;  // per stretch between consecutive state nodes: the cap is the chord
};

// The collocation solution in the served representation (see the top of this file).
// progress: only its cancellation, reported at `fraction` (where the Ipopt solve ended).
// reachability: the status of reachability's solve of the same problem (the warm start). Ipopt
// has solved the discretised problem; if no served profile under its solution holds the limits,
// the result is infeasible only when reachability, too, found the path infeasible, and
// numerical_error otherwise, with the advice that the grid is too coarse (it once said
// "infeasible" of a path reachability solves, see CollocationCurve).
void serve(const Problem& problem, const PathConstraints& constraints,
           const RadauTranscription& tr, const std::vector<double>& z, SolveStatus reachability,
           SolveResult& result, const ProgressFn& progress, double fraction) {
  const CollocationCurve curve(tr, z);
  internal::NodalGrid grid(constraints, CollocationCurve::serving_grid(tr),
                           problem.sdot_start * problem.sdot_start,
                           problem.sdot_end * problem.sdot_end,
                           [curve](double s) { return curve(s); });
  const std::string ipopt = result.stats.detail;
  result.stats.detail.clear();
  const ProgressFn at_end = [&progress, fraction](double, int round) {
    return progress(fraction, round);
  };
  internal::solve_and_check(problem, grid, "served on the collocation's nodes", result, true,
                            progress ? at_end : ProgressFn{});
  if (result.status == SolveStatus::kNumericalError) {
    // A path that stops (docs/method.md §2.2, "Paths that stop"): served once more with the
    // stops as nodes and the control points beside them capped.
    const std::vector<double> stops = internal::path_stops(problem.path);
    if (!stops.empty()) {
      SolveResult again = result;
      again.message.clear();
      again.stats.detail.clear();
      internal::NodalGrid stopped(constraints, CollocationCurve::serving_grid(tr),
                                  problem.sdot_start * problem.sdot_start,
                                  problem.sdot_end * problem.sdot_end,
                                  [curve](double s) { return curve(s); });
      stopped.set_stops(stops);
      internal::solve_and_check(problem, stopped,
                                "served on the collocation's nodes with the path's " +
                                    std::to_string(stops.size()) + " stops as nodes",
                                again, true, progress ? at_end : ProgressFn{});
      if (again.status == SolveStatus::kOptimal || again.status == SolveStatus::kCancelled) {
        result = std::move(again);
      } else {
        result.stats.detail += "; with the stops as nodes: " + again.message;
      }
    }
  }
  const double own = tr.segment_time(z.data());
  if (result.status == SolveStatus::kInfeasible && reachability != SolveStatus::kInfeasible) {
    result.status = SolveStatus::kNumericalError;
    result.message =
        "collocation on " + std::to_string(tr.elements()) +
        " elements: Ipopt solved the discretised problem, but no profile under its "
        "solution holds the limits (" + result.message + "); " +
        (reachability == SolveStatus::kOptimal
             ? "the path is not infeasible (reachability solves it): the grid is too coarse for it"
             : "reachability did not find the path infeasible either: the grid may be too coarse") +
        ", use more grid points (default 201) or reachability";
  }
  if (result.stats.detail.empty()) result.stats.detail = "not served";
  result.stats.detail = ipopt + "; " + result.stats.detail + "; collocation's own time " +
                        std::to_string(own) + " s";
}

// Zero-inertia points (docs/method.md §2.4, "Mesh"): where a torque or acceleration row's u
// coefficient a_k(s) changes sign the row bounds x alone, and a collocation polynomial across
// such a point dips below the optimum on the element before it (measured on R1: the served
// profile 1.1e-4 above the exact time with the point an element boundary, 1.7e-4 without).
// So the nearest interior boundary moves onto each root, and boundaries half an element before
// and after it are added (R1 3.5e-5, R2 2.2e-5; R1 has 11 such points). Roots are bisected on
// the rows' own a_k.
std::vector<double> with_zero_inertia_boundaries(const PathConstraints& c, std::vector<double> b) {
  ConstraintRows r0, r1, rm;
  std::vector<double> roots;
  for (std::size_t e = 0; e + 1 < b.size(); ++e) {
    c.evaluate(b[e], r0);
    c.evaluate(b[e + 1], r1);
    for (int k = 0; k < c.rows(); ++k) {
      if (c.kind(k) == RowKind::kVelocity || !(r0.a[k] * r1.a[k] < 0.0)) continue;
      double lo = b[e], hi = b[e + 1], f_lo = r0.a[k];
      for (int it = 0; it < 60 && hi - lo > 1e-14; ++it) {
        const double mid = 0.5 * (lo + hi);
        c.evaluate(mid, rm);
        if ((rm.a[k] < 0.0) == (f_lo < 0.0)) {
          lo = mid;
          f_lo = rm.a[k];
        } else {
          hi = mid;
        }
      }
      roots.push_back(0.5 * (lo + hi));
    }
  }
  // Roots of several rows closer than 1e-5 of an element are one (two of them 2.9e-9 apart
  // once made an element of that length from their added boundaries, and the served profile's
  // nodes in it 1.9e-9 over their rows); an added boundary within 1e-3 of an element of
  // another boundary is left out.
  std::sort(roots.begin(), roots.end());
  std::vector<std::pair<double, double>> extra;  // boundary, its root's element length
  double last = -1.0;
  for (double r : roots) {
    const auto it = std::lower_bound(b.begin() + 1, b.end() - 1, r);
    std::size_t i = static_cast<std::size_t>(it - b.begin());
    if (i > 1 && r - b[i - 1] < b[i] - r) --i;
    if (i < 1 || i + 1 >= b.size()) continue;
    const double h = 0.5 * (b[i + 1] - b[i - 1]);
    if (r - last < 1e-5 * h) continue;
    last = r;
    b[i] = r;
    extra.emplace_back(r - 0.5 * h, h);
    extra.emplace_back(r + 0.5 * h, h);
  }
  const std::size_t given = b.size();
  for (const auto& [e, h] : extra) {
    if (!(e > 0.0 && e < 1.0)) continue;
    if (std::none_of(b.begin(), b.end(), [&](double p) { return std::abs(p - e) < 1e-3 * h; })) b.push_back(e);
  }
  std::sort(b.begin() + static_cast<std::ptrdiff_t>(given), b.end());
  return internal::merged_grid(std::move(b));
}

void validate(const Problem& problem, const SolveOptions& options) {
  if (options.grid_points != 0 && options.grid_points < 2) {
    throw std::invalid_argument("options.grid_points: must be 0 (default) or >= 2");
  }
  if (!(options.derivative_weight >= 0.0) || !std::isfinite(options.derivative_weight)) {
    throw std::invalid_argument("options.derivative_weight: must be finite and >= 0");
  }
  if (options.derivative_weight > 0.0 && options.derivative_form == DerivativeWeighting::kControlRate) {
    const bool velocity_reference = problem.control == ControlSignal::kVelocityReference;
    const auto& lim = problem.limits;
    if (velocity_reference ? !(lim.control_min && lim.control_max)
                           : !(problem.model && lim.torque_min && lim.torque_max)) {
      throw std::invalid_argument(
          std::string("options.derivative_form: control_rate weights the bounded ") +
          (velocity_reference ? "velocity references (limits.control_min/max)"
                              : "torques (a model and limits.torque_min/max)") +
          ", which the problem does not have");
    }
  }
  if (!(options.tolerance > 0.0) || !std::isfinite(options.tolerance)) {
    throw std::invalid_argument("options.tolerance: must be finite and > 0");
  }
  if (options.max_iterations < 0) {
    throw std::invalid_argument("options.max_iterations: must be >= 0");
  }
  if (!(options.max_cpu_time_s > 0.0)) {
    throw std::invalid_argument("options.max_cpu_time_s: must be > 0");
  }
  if (!(problem.sdot_start >= 0.0) || !std::isfinite(problem.sdot_start)) {
    throw std::invalid_argument("problem.sdot_start: must be finite and >= 0");
  }
  if (!(problem.sdot_end >= 0.0) || !std::isfinite(problem.sdot_end)) {
    throw std::invalid_argument("problem.sdot_end: must be finite and >= 0");
  }
}

std::string describe(const NlpRun& run) {
  return run.status_name + " after " +
         std::to_string(run.iterations) + " iterations";
}

}  // namespace

SolveResult solve_collocation(const Problem& problem, const SolveOptions& options,
                              const ProgressFn& progress) {
  validate(problem, options);
  const PathConstraints constraints(problem);
  const bool weighted = options.derivative_weight > 0.0;
  const int grid_points = options.grid_points > 0
                              ? options.grid_points
                              : (weighted ? kWeightedDefaultGridPoints : kDefaultGridPoints);

  SolveResult result;
  result.method = Method::kCollocation;
  result.stats.grid_points = grid_points;

  internal::TranscriptionSpec spec;
  spec.elements = grid_points - 1;
  spec.x_start = problem.sdot_start * problem.sdot_start;
  spec.x_end = problem.sdot_end * problem.sdot_end;
  spec.derivative_weight = 0.0;
  const int depth = std::min(kMaxGradingDepth, spec.elements / 16);
  spec.boundaries = graded_mesh(spec.elements, depth);
  // Zero-inertia boundaries against the dips of a bang-bang solution (see there); a weighted
  // one is smooth there (R2, rho 1e-4: the served time 1.2e-5 lower without them, and the
  // solve 10 % faster).
  if (!weighted) spec.boundaries = with_zero_inertia_boundaries(constraints, spec.boundaries);
  spec.elements = static_cast<int>(spec.boundaries.size()) - 1;
  const RadauTranscription pure(constraints, spec);
  if (pure.trivially_infeasible()) {
    result.status = SolveStatus::kInfeasible;
    result.message = "a velocity-type path constraint excludes every speed at some point";
    result.stats.detail = "not solved";
    return result;
  }

  const WarmStart ws = reachability_warm_start(problem, options, progress);
  if (ws.reachability_status == SolveStatus::kCancelled) {
    result.status = SolveStatus::kCancelled;
    result.message = "collocation: cancelled during reachability's warm start";
    result.stats.detail = "not solved";
    return result;
  }
  if (ws.reachability_status == SolveStatus::kInfeasible) {
    // Reachability's passes prove infeasibility on their grid (no speed at some node can reach
    // the end within the limits, docs/method.md §2.2); Ipopt, started from the slow fallback,
    // only iterates to its limit on such a problem (an outside check: grav_over_limit,
    // Maximum_Iterations_Exceeded after 3000 iterations with no word of why). Its reason is
    // the answer.
    result.status = SolveStatus::kInfeasible;
    const std::string reason = ws.reachability_message.rfind("infeasible: ", 0) == 0
                                   ? ws.reachability_message.substr(12)
                                   : ws.reachability_message;
    result.message = "infeasible (found by reachability, the warm start; collocation not run): " + reason;
    result.stats.detail = "not solved";
    return result;
  }
  const bool reachability_pure = ws.reachability_status == SolveStatus::kOptimal;
  // Where pure_time_s comes from: see the top of this file.
  const bool pure_solve = !weighted || !reachability_pure;

  std::vector<double> z0 = initial_point(pure, ws);
  double x_scale = 1.0, obj_scale = 1.0;
  start_scales(pure, z0, x_scale, obj_scale);
  NlpRun first;
  if (pure_solve) {
    const ProgressWindow window{&progress, 0.0, weighted ? 0.5 : 1.0, 0};
    first = run_ipopt(pure, z0, x_scale, obj_scale, options, options.max_cpu_time_s, window);
    result.stats.iterations = first.iterations;
  }
  const RadauTranscription* final_tr = &pure;
  const NlpRun* final_run = &first;
  std::optional<RadauTranscription> weighted_tr;
  NlpRun second;
  if (weighted) {
    const SolveStatus first_status =
        first.z.empty() ? SolveStatus::kNumericalError : first.status;
    if (pure_solve && first_status == SolveStatus::kOptimal) {
      result.pure_time_s = pure.segment_time(first.z.data());
      result.pure_time_method = Method::kCollocation;
      // The pure profile in the served representation, kept beside the weighted one.
      SolveResult pure_served;
      serve(problem, constraints, pure, first.z, ws.reachability_status, pure_served, progress, 0.5);
      if (pure_served.status == SolveStatus::kOptimal) result.pure_profile = std::move(pure_served.profile);
      z0 = first.z;
    } else if (reachability_pure) {
      result.pure_time_s = ws.reachability_time_s;
      result.pure_time_method = Method::kReachability;
      Profile kept;
      kept.s = ws.s;
      kept.x = ws.x;
      kept.u = ws.u;
      result.pure_profile = std::move(kept);
    }
    const double budget = options.max_cpu_time_s - first.cpu_time_s;
    // A cancelled or timed-out pure solve ends here; any other failure of it still leaves
    // the weighted problem worth a try (its u is smooth, which conditions it better).
    if (pure_solve && (first_status == SolveStatus::kCancelled || budget <= 0.0 ||
                       first_status == SolveStatus::kTimeLimit)) {
      result.stats.detail = first.status_name;
      result.status = first_status == SolveStatus::kCancelled ? SolveStatus::kCancelled
                                                              : SolveStatus::kTimeLimit;
      result.message = "collocation (Ipopt), pure solve: " + describe(first);
      return result;
    }
    spec.derivative_weight = options.derivative_weight;
    spec.derivative_form = options.derivative_form;
    spec.weighted_kind = problem.control == ControlSignal::kVelocityReference ? RowKind::kControl
                                                                              : RowKind::kTorque;
    if (spec.derivative_form == DerivativeWeighting::kControlRate) {
      // The pure optimum's time steps weight the signal's rate (radau_transcription.hpp).
      spec.rate_reference_x.resize(static_cast<std::size_t>(pure.num_nodes()));
      for (int n = 0; n < pure.num_nodes(); ++n) spec.rate_reference_x[n] = pure.node_x(z0.data(), n);
    }
    weighted_tr.emplace(constraints, spec);
    if (weighted_tr->has_w() && !pure.has_w()) {
      // The weighted signal brought w = sqrt(x) (viscous terms in rows without bounds): the
      // w block comes last, after x and u, which keep their places.
      z0.resize(static_cast<std::size_t>(weighted_tr->num_variables()));
      for (int n = 1; n < pure.num_nodes() - 1; ++n) {
        z0[weighted_tr->w_index(n)] = std::sqrt(std::max(0.0, z0[weighted_tr->x_index(n)]));
      }
    }
    start_scales(*weighted_tr, z0, x_scale, obj_scale);
    const ProgressWindow window{&progress, pure_solve ? 0.5 : 0.0, 1.0, first.iterations};
    second = run_ipopt(*weighted_tr, z0, x_scale, obj_scale, options, budget, window);
    result.stats.iterations += second.iterations;
    final_tr = &*weighted_tr;
    final_run = &second;
  }

  result.stats.detail = final_run->status_name;
  if (weighted && pure_solve) {
    result.stats.detail += std::string("; pure solve: ") + describe(first);
  }
  result.status =
      final_run->z.empty() ? SolveStatus::kNumericalError : final_run->status;
  if (result.status != SolveStatus::kOptimal) {
    result.message = "collocation (Ipopt): " + describe(*final_run);
    // Ipopt's "infeasible" is local (its restoration phase found no feasible point from where it
    // was); a problem reachability has solved is not infeasible (an outside check's 1-joint
    // path that nearly stops was called infeasible after 641 iterations).
    if (result.status == SolveStatus::kInfeasible && ws.reachability_status != SolveStatus::kInfeasible) {
      result.status = SolveStatus::kNumericalError;
      result.message += ws.reachability_status == SolveStatus::kOptimal
                            ? "; the problem is not infeasible: reachability solves it (T = " +
                                  internal::format_double(ws.reachability_time_s) + " s)"
                            : "; reachability did not find the problem infeasible either";
    }
    return result;
  }
  double objective = 0.0;
  final_tr->objective(final_run->z.data(), objective);
  serve(problem, constraints, *final_tr, final_run->z, ws.reachability_status, result, progress, 1.0);
  result.stats.objective = objective;
  return result;
}

}  // namespace optrack::engine
