// Tracking run: PVC against a plant, and the paper's figures of merit (tracking.hpp). The loop
// (run_tracking) hands each period to its parts: the deviation figures (PathDeviation, at the
// tip and the flange), the per-period metrics of the command and the motion, the table-driven
// event detector and the slowdown ledger. What the run means in words is the presentation's
// (api::tracking_summary).
#include "optrack/engine/tracking.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

namespace optrack::engine {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

[[noreturn]] void fail(const std::string& field, const std::string& message) {
  throw std::invalid_argument(field + ": " + message);
}

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

}  // namespace

const char* to_string(TrackingStatus status) {
  switch (status) {
    case TrackingStatus::kReachedEnd: return "reached_end";
    case TrackingStatus::kStopped: return "stopped";
    case TrackingStatus::kTimeout: return "timeout";
    case TrackingStatus::kDiverged: return "diverged";
  }
  return "?";
}

const char* to_string(SlowdownReason reason) {
  switch (reason) {
    case SlowdownReason::kStartHold: return "start_hold";
    case SlowdownReason::kCrossedBounds: return "crossed_bounds";
    case SlowdownReason::kEndCreep: return "end_creep";
    case SlowdownReason::kTorqueLimit: return "torque_limit";
    case SlowdownReason::kBrakingLimit: return "braking_limit";
    case SlowdownReason::kKinematicLimit: return "kinematic_limit";
    case SlowdownReason::kBrakingMargin: return "braking_margin";
    case SlowdownReason::kScaledReference: return "scaled_reference";
    case SlowdownReason::kOther: return "other";
  }
  return "?";
}

const char* to_string(TrackingEventKind kind) {
  switch (kind) {
    case TrackingEventKind::kCrossedBounds: return "crossed_bounds";
    case TrackingEventKind::kTorqueClamped: return "torque_clamped";
    case TrackingEventKind::kGuardOverridden: return "guard_overridden";
    case TrackingEventKind::kSingularOutOfRange: return "singular_out_of_range";
    case TrackingEventKind::kStartHold: return "start_hold";
    case TrackingEventKind::kCreep: return "creep";
    case TrackingEventKind::kEndSnap: return "end_snap";
    case TrackingEventKind::kLambdaCut: return "lambda_cut";
    case TrackingEventKind::kTorqueViolation: return "torque_violation";
  }
  return "?";
}

TrackingPlan make_tracking_plan(const Problem& problem, const SolveResult& result) {
  TrackingPlan plan;
  plan.path = problem.path;
  plan.nominal = NominalProfile::from_profile(result.profile);
  plan.planned_time_s = result.traverse_time_s;
  plan.pure_time_s = result.pure_time_s;
  plan.control = problem.control;
  return plan;
}

// --- TcpPath -----------------------------------------------------------------------------

TcpPath::TcpPath(const JointPath& path, const RigidBodyModel& kinematics, int samples,
                 const Eigen::Vector3d& point_in_tool_m) {
  if (samples < 2) fail("samples", "must be >= 2");
  if (path.dof() != kinematics.dof()) fail("kinematics", "dof differs from the path's");
  points_.resize(static_cast<std::size_t>(samples));
  PathPoint p;
  for (int k = 0; k < samples; ++k) {
    path.evaluate(static_cast<double>(k) / (samples - 1), p);
    points_[static_cast<std::size_t>(k)] = kinematics.tool_pose(p.q) * point_in_tool_m;
  }
  build_blocks();
}

TcpPath::TcpPath(std::vector<Eigen::Vector3d> points) : points_(std::move(points)) {
  if (points_.size() < 2) fail("points", "must be >= 2");
  build_blocks();
}

void TcpPath::distances_of(const std::vector<Eigen::Vector3d>& other, double& rms, double& max) const {
  double sum = 0.0;
  max = 0.0;
  std::size_t hint = kNoHint;
  for (const Eigen::Vector3d& p : other) {
    const double d = distance(p, hint);
    sum += d * d;
    max = std::max(max, d);
  }
  rms = other.empty() ? std::numeric_limits<double>::quiet_NaN()
                      : std::sqrt(sum / static_cast<double>(other.size()));
}

double TcpPath::segment_distance(std::size_t k, const Eigen::Vector3d& p, double& frac,
                                 double* beyond) const {
  const Eigen::Vector3d& a = points_[k];
  const Eigen::Vector3d d = points_[k + 1] - a;
  const double len2 = d.squaredNorm();
  const double raw = len2 > 0.0 ? (p - a).dot(d) / len2 : 0.0;
  // With `beyond`, the first and last segments extend beyond the path's ends (end tangents).
  const bool first = beyond != nullptr && k == 0;
  const bool last = beyond != nullptr && k + 2 == points_.size();
  const double lo = first ? -std::numeric_limits<double>::infinity() : 0.0;
  const double hi = last ? std::numeric_limits<double>::infinity() : 1.0;
  const double f = std::clamp(raw, lo, hi);
  if (beyond != nullptr) {
    const double len = std::sqrt(len2);
    *beyond = f < 0.0 ? -f * len : (f > 1.0 ? (f - 1.0) * len : 0.0);
  }
  frac = std::clamp(f, 0.0, 1.0);
  return (a + f * d - p).norm();
}

// Bounding spheres of kBlock consecutive segments: a block whose sphere is further from p
// than the best distance so far cannot hold the closest point, so the search below is global
// (exact) at about the cost of a local one.
void TcpPath::build_blocks() {
  const std::size_t segments = points_.size() - 1;
  blocks_.clear();
  for (std::size_t b0 = 0; b0 < segments; b0 += kBlock) {
    const std::size_t b1 = std::min(b0 + kBlock, segments);  // points b0 .. b1
    Eigen::Vector3d lo = points_[b0], hi = points_[b0];
    for (std::size_t k = b0; k <= b1; ++k) {
      lo = lo.cwiseMin(points_[k]);
      hi = hi.cwiseMax(points_[k]);
    }
    const Eigen::Vector3d c = 0.5 * (lo + hi);
    double r = 0.0;
    for (std::size_t k = b0; k <= b1; ++k) r = std::max(r, (points_[k] - c).norm());
    blocks_.push_back({c, r});
  }
}

double TcpPath::distance(const Eigen::Vector3d& p, std::size_t& hint, double* s_closest,
                         double* beyond_end) const {
  const std::size_t segments = points_.size() - 1;
  double best = std::numeric_limits<double>::infinity(), best_frac = 0.0, frac = 0.0;
  std::size_t best_k = 0;
  auto try_segment = [&](std::size_t k) {
    const double d = segment_distance(k, p, frac);
    if (d < best) {
      best = d;
      best_k = k;
      best_frac = frac;
    }
  };
  // The hint's neighbourhood first (usually the answer, so that most blocks are pruned), then
  // every block that may hold a closer point. A walk from the hint alone stopped in a local
  // minimum of a curved or folded tip path and reported 322 mm for a tip 1 mm from the path
  // (outside check, 2026-12-18).
  if (hint < segments) {
    const std::size_t from = hint >= 8 ? hint - 8 : 0, to = std::min(segments, hint + 24);
    for (std::size_t k = from; k < to; ++k) try_segment(k);
  }
  for (std::size_t b = 0; b < blocks_.size(); ++b) {
    if ((p - blocks_[b].centre).norm() - blocks_[b].radius >= best) continue;
    const std::size_t b0 = b * kBlock, b1 = std::min(b0 + kBlock, segments);
    for (std::size_t k = b0; k < b1; ++k) try_segment(k);
  }
  hint = best_k;
  // The search uses the plain polyline distance (an end tangent's extension may pass close to
  // other parts of a curved path); only the closest segment is then taken as extended, so that
  // a tip that overshoots an end along the path counts as beyond it (*beyond_end), not off it.
  double beyond = 0.0;
  best = segment_distance(best_k, p, best_frac, &beyond);
  if (beyond_end != nullptr) *beyond_end = beyond;
  if (s_closest != nullptr) {
    *s_closest = (static_cast<double>(best_k) + best_frac) / static_cast<double>(segments);
  }
  return best;
}

// --- PathDeviation -----------------------------------------------------------------------

namespace {

std::vector<Eigen::Vector3d> sample_tips(const Eigen::MatrixXd& samples, const RigidBodyModel& kin,
                                         const Eigen::Vector3d& tip) {
  std::vector<Eigen::Vector3d> out(static_cast<std::size_t>(samples.rows()));
  for (Eigen::Index k = 0; k < samples.rows(); ++k) {
    out[static_cast<std::size_t>(k)] = kin.tool_pose(samples.row(k).transpose()) * tip;
  }
  return out;
}

}  // namespace

PathDeviation::PathDeviation(const JointPath& path, const RigidBodyModel& kinematics,
                             const Eigen::Vector3d& tip_in_tool_m, int path_samples,
                             const Eigen::MatrixXd& samples)
    : kin_(kinematics.description(), kinematics.payload(), kinematics.options()),
      path_(path),
      tip_(tip_in_tool_m),
      tip_path_(path, kin_, path_samples, tip_in_tool_m),
      flange_path_(path, kin_, path_samples) {
  if (!tip_.allFinite()) fail("tip_in_tool_m", "must be finite");
  if (samples.size() > 0) {
    if (samples.cols() != path.dof()) fail("samples", "dof differs from the path's");
    if (samples.rows() < 2) fail("samples", "must have >= 2 rows");
    identified_.emplace(sample_tips(samples, kin_, tip_));
  }
}

PathDeviation::Measurement PathDeviation::measure(const Eigen::Ref<const Eigen::VectorXd>& q) {
  const Eigen::Isometry3d pose = kin_.tool_pose(q);
  Measurement m;
  m.tip_m = pose * tip_;
  m.tip = tip_path_.distance(m.tip_m, tip_hint_, nullptr, &m.beyond_end);
  m.flange = flange_path_.distance(pose.translation(), flange_hint_);
  if (identified_) m.identified = identified_->distance(m.tip_m, identified_hint_);
  return m;
}

bool PathDeviation::spline_deviation(int points, double& rms, double& max) const {
  if (!identified_ || points < 2) return false;
  const TcpPath spline(path_, kin_, points, tip_);
  identified_->distances_of(spline.points(), rms, max);
  return true;
}

// --- run_tracking: its parts -------------------------------------------------------------

namespace {

// The Cartesian figures of a run: every plant step's configuration measured (PathDeviation),
// accumulated into the result's deviations.
class DeviationFigures {
 public:
  DeviationFigures(const TrackingPlan& plan, const RigidBodyModel& kinematics, const TrackingOptions& o)
      : meter_(plan.path, kinematics, o.tip_in_tool_m, o.path_samples, plan.samples) {}

  /// The configuration at (t, sigma); its tip and tip deviation to *tip / *deviation.
  void measure(const Eigen::VectorXd& q, double t, double sigma, Eigen::Vector3d* tip = nullptr,
               double* deviation = nullptr) {
    const PathDeviation::Measurement m = meter_.measure(q);
    const double total = meter_.has_samples() ? m.identified : m.tip;
    if (total > total_.max) {
      max_t_ = t;
      max_sigma_ = sigma;
    }
    total_.add(total);
    tip_.add(m.tip);
    flange_.add(m.flange);
    overshoot_ = std::max(overshoot_, m.beyond_end);
    if (tip != nullptr) *tip = m.tip_m;
    if (deviation != nullptr) *deviation = m.tip;
  }

  void finish(const TrackingOptions& o, TrackingResult& res) const {
    res.has_tcp = true;
    res.tip_in_tool_m = o.tip_in_tool_m;
    double rms = 0.0, max = 0.0;
    if (meter_.spline_deviation(o.spline_check_points, rms, max)) {
      res.spline_deviation_rms_m = rms;
      res.spline_deviation_max_m = max;
    }
    if (total_.count == 0) return;
    res.max_deviation_m = total_.max;
    res.rms_deviation_m = total_.rms();
    res.max_deviation_t_s = max_t_;
    res.max_deviation_sigma = max_sigma_;
    res.tracking_deviation_max_m = tip_.max;
    res.tracking_deviation_rms_m = tip_.rms();
    res.flange_deviation_max_m = flange_.max;
    res.flange_deviation_rms_m = flange_.rms();
    res.ring_min_clearance_m = o.ring_inner_radius_m - o.bar_radius_m - total_.max;
    res.max_end_overshoot_m = overshoot_;
  }

 private:
  struct Accumulator {
    double max = 0.0, sum_sq = 0.0;
    long count = 0;
    void add(double d) {
      max = std::max(max, d);
      sum_sq += d * d;
      ++count;
    }
    double rms() const { return std::sqrt(sum_sq / static_cast<double>(count)); }
  };
  PathDeviation meter_;
  Accumulator total_, tip_, flange_;
  double overshoot_ = 0.0, max_t_ = 0.0, max_sigma_ = 0.0;
};

// "On a limit" (TrackingResult::limit_fraction): a signal within at_limit_tolerance of its
// half range from the reserve-reduced limit, or a joint speed within that fraction of its
// velocity limit. The same test for the plan and for every period of the run.
class LimitTest {
 public:
  LimitTest(const PathVelocityController& pvc, const TrackingOptions& o)
      : lo_(pvc.reduced_torque_min()), hi_(pvc.reduced_torque_max()),
        vlim_(o.pvc.velocity_limit), tol_(o.at_limit_tolerance) {}
  bool on_torque_limit(const Eigen::VectorXd& tau) const {
    for (Eigen::Index i = 0; i < tau.size(); ++i) {
      const double hr = 0.5 * (hi_[i] - lo_[i]);
      const double band = tol_ * hr;
      if (std::isfinite(hr) && (tau[i] >= hi_[i] - band || tau[i] <= lo_[i] + band)) return true;
    }
    return false;
  }
  bool on_velocity_limit(const Eigen::VectorXd& qd) const {
    for (Eigen::Index i = 0; i < vlim_.size() && i < qd.size(); ++i) {
      if (std::isfinite(vlim_[i]) && std::abs(qd[i]) >= (1.0 - tol_) * vlim_[i]) return true;
    }
    return false;
  }

 private:
  const Eigen::VectorXd &lo_, &hi_, &vlim_;
  double tol_;
};

// The plan's own share of time on a limit, at each interval's midpoint with the controller's
// model: what the tracked share compares to.
double planned_limit_fraction(const TrackingPlan& plan, const TorqueModel& model, const LimitTest& limits) {
  const std::vector<double>& ns = plan.nominal.s();
  const std::vector<double>& nx = plan.nominal.x();
  const std::vector<double>& nu = plan.nominal.u();
  const std::vector<double>& nt = plan.nominal.t();
  double on = 0.0;
  for (std::size_t k = 0; k + 1 < ns.size(); ++k) {
    const double xm = 0.5 * (nx[k] + nx[k + 1]);
    const PathPoint pp = plan.path.evaluate(0.5 * (ns[k] + ns[k + 1]));
    const Eigen::VectorXd qd = pp.d1 * std::sqrt(xm);
    if (limits.on_velocity_limit(qd) ||
        limits.on_torque_limit(model.inverse_dynamics(pp.q, qd, pp.d1 * nu[k] + pp.d2 * xm))) {
      on += nt[k + 1] - nt[k];
    }
  }
  return nt.back() > 0.0 ? on / nt.back() : 0.0;
}

// The run's events (TrackingResult::events), at most max_events kept.
class EventLog {
 public:
  EventLog(TrackingResult& res, std::size_t max_events) : res_(res), max_(max_events) {}
  void add(double t, double sigma, TrackingEventKind kind, int joint, double value) {
    if (res_.events.size() < max_) {
      res_.events.push_back({t, sigma, kind, joint, value});
    } else {
      ++res_.events_dropped;
    }
  }

 private:
  TrackingResult& res_;
  std::size_t max_;
};

// Per-period figures of the commanded signal and the measured motion: limit violations and
// excursions, the signal's largest ratio to its range, the joint errors, the time on a
// limit, and the joints' period-mean speeds against their velocity limits.
class PeriodMetrics {
 public:
  PeriodMetrics(int n, double period_s, const PathVelocityController& pvc, const TrackingOptions& o)
      : n_(n), h_(period_s), tmin_(o.pvc.torque_min), tmax_(o.pvc.torque_max),
        rlo_(pvc.reduced_torque_min()), rhi_(pvc.reduced_torque_max()), vlim_(o.pvc.velocity_limit),
        limits_(pvc, o), q_prev_(n) {}

  const LimitTest& limits() const { return limits_; }

  /// The measured positions at the start of a period: the last period's mean speeds.
  void measured(const Eigen::VectorXd& q, TrackingResult& res) {
    if (have_q_prev_) {
      bool over = false;
      for (Eigen::Index i = 0; i < vlim_.size() && i < q.size(); ++i) {
        if (!std::isfinite(vlim_[i]) || !(vlim_[i] > 0.0)) continue;
        const double speed_ratio = std::abs(q[i] - q_prev_[i]) / h_ / vlim_[i];
        res.max_velocity_ratio = std::max(res.max_velocity_ratio, speed_ratio);
        over |= speed_ratio > 1.0 + 1e-9;
      }
      res.velocity_excess_periods += over;
    }
    q_prev_ = q;
    have_q_prev_ = true;
  }

  /// A period's command: independent checks against the limits (a violation is an event).
  void commanded(const PvcStep& st, bool before_end, double t, EventLog& events, TrackingResult& res) {
    bool violation = false, excursion = false;
    for (int i = 0; i < n_; ++i) {
      const double tau = st.tau[i];
      const double hr = 0.5 * (tmax_[i] - tmin_[i]);
      const double tol = std::isfinite(hr) ? 1e-9 * hr : 0.0;
      if (tau > tmax_[i] + tol || tau < tmin_[i] - tol) {
        violation = true;
        events.add(t, st.sigma, TrackingEventKind::kTorqueViolation, i, tau);
      }
      if (tau > rhi_[i] + tol || tau < rlo_[i] - tol) excursion = true;
      if (std::isfinite(hr)) {
        const double mid = 0.5 * (tmax_[i] + tmin_[i]);
        res.max_torque_ratio = std::max(res.max_torque_ratio, std::abs(tau - mid) / hr);
      }
      res.max_tracking_error_rad[i] = std::max(res.max_tracking_error_rad[i], std::abs(st.error[i]));
    }
    res.torque_violations += violation;
    res.reserve_excursions += excursion;
    if (before_end) {
      const bool at_limit = limits_.on_torque_limit(st.tau);
      ++periods_before_end_;
      saturated_periods_ += at_limit;
      limited_periods_ += at_limit || limits_.on_velocity_limit(st.qd_ref);
    }
    res.lambda_min = std::min(res.lambda_min, st.lambda);
    res.max_crossing_excess = std::max(res.max_crossing_excess, st.crossing_excess);
  }

  void finish(TrackingResult& res) const {
    const auto share = [this](long k) {
      return periods_before_end_ > 0 ? static_cast<double>(k) / static_cast<double>(periods_before_end_) : 0.0;
    };
    res.saturation_fraction = share(saturated_periods_);
    res.limit_fraction = share(limited_periods_);
  }

 private:
  int n_;
  double h_;
  const Eigen::VectorXd &tmin_, &tmax_, &rlo_, &rhi_, &vlim_;
  LimitTest limits_;
  Eigen::VectorXd q_prev_;  // measured positions at the last period's start
  bool have_q_prev_ = false;
  long periods_before_end_ = 0, saturated_periods_ = 0, limited_periods_ = 0;
};

// Events on the rising edges of the PVC's flags (or, for every_period rules, in every period
// the flag is set), one table row per kind: its flag, the joint it names, its value.
struct EdgeRule {
  bool PvcFlags::*flag;
  TrackingEventKind kind;
  int (*joint)(const PvcStep&);
  double (*value)(const PvcStep&);
  bool every_period;
};

int no_joint(const PvcStep&) { return -1; }
int upper_joint(const PvcStep& st) { return st.upper.dynamic_joint(); }

const EdgeRule kEdgeRules[] = {
    {&PvcFlags::crossed, TrackingEventKind::kCrossedBounds, upper_joint,
     [](const PvcStep& st) { return st.crossing_excess; }, false},
    {&PvcFlags::torque_clamped, TrackingEventKind::kTorqueClamped, no_joint,
     [](const PvcStep&) { return 0.0; }, false},
    {&PvcFlags::guard_overridden, TrackingEventKind::kGuardOverridden, upper_joint,
     [](const PvcStep& st) { return st.bound_max; }, false},
    {&PvcFlags::singular_out_of_range, TrackingEventKind::kSingularOutOfRange, no_joint,
     [](const PvcStep&) { return 0.0; }, false},
    {&PvcFlags::start_hold, TrackingEventKind::kStartHold, no_joint,
     [](const PvcStep& st) { return st.error.cwiseAbs().maxCoeff(); }, false},
    {&PvcFlags::creeping, TrackingEventKind::kCreep, no_joint,
     [](const PvcStep& st) { return st.sigma_dot; }, false},
    {&PvcFlags::end_snap, TrackingEventKind::kEndSnap, no_joint,
     [](const PvcStep& st) { return st.end_speed; }, true},
};

class EventDetector {
 public:
  /// The step just taken; `lambda_after` and `lambda_joint` are the controller's after it.
  void observe(double t, const PvcStep& st, double lambda_after, int lambda_joint, EventLog& events) {
    for (const EdgeRule& rule : kEdgeRules) {
      if (st.flags.*rule.flag && (rule.every_period || !(prev_flags_.*rule.flag))) {
        events.add(t, st.sigma, rule.kind, rule.joint(st), rule.value(st));
      }
    }
    // Only cuts of some size are events; the ratio law's tiny trims are counted.
    if (lambda_after < prev_lambda_ - 1e-12 && lambda_after < st.lambda && st.lambda - lambda_after > 1e-3) {
      events.add(t, st.sigma, TrackingEventKind::kLambdaCut, lambda_joint, lambda_after);
    }
    prev_flags_ = st.flags;
    prev_lambda_ = lambda_after;
  }

 private:
  PvcFlags prev_flags_;
  double prev_lambda_ = 1.0;
};

// Why a period lost time against the plan (SlowdownReason, first match in the enum's order),
// and the joint it is attributed to: the one place a step's bound sources are read for it.
std::pair<SlowdownReason, int> slowdown_cause(const PvcStep& st, const PathVelocityController& pvc,
                                              const NominalProfile& plan_nominal) {
  const PvcFlags& f = st.flags;
  if (f.crossed) return {SlowdownReason::kCrossedBounds, st.upper.dynamic_joint()};
  if (f.creeping) return {SlowdownReason::kEndCreep, -1};
  if (f.clipped_upper) {
    return {st.upper.kinematic() ? SlowdownReason::kKinematicLimit : SlowdownReason::kTorqueLimit,
            st.upper.dynamic_joint()};
  }
  if (f.clipped_lower) {
    return {st.lower.kinematic() ? SlowdownReason::kKinematicLimit : SlowdownReason::kBrakingLimit,
            st.lower.dynamic_joint()};
  }
  if (st.lambda < 1.0 - 1e-9) return {SlowdownReason::kScaledReference, std::max(pvc.lambda_joint(), -1)};
  if (pvc.nominal().at(st.sigma).x < (1.0 - 1e-9) * plan_nominal.at(st.sigma).x) {
    return {SlowdownReason::kBrakingMargin, -1};
  }
  return {SlowdownReason::kOther, -1};
}

// Time lost against the plan, period by period: consecutive periods of the same cause form a
// stretch; stretches of the same cause closer than kMergeGap in sigma are merged at the end,
// so that a bound that toggles every other period still reads as one stretch.
class SlowdownLedger {
 public:
  explicit SlowdownLedger(const TrackingPlan& plan, double period_s) : plan_(plan), h_(period_s) {}

  /// The period just run (before the end was reached): st is its record, pvc the controller
  /// after it, t its start.
  void add(double t, const PvcStep& st, const PathVelocityController& pvc, TrackingResult& res) {
    const PvcFlags& f = st.flags;
    if (f.start_hold) {
      if (!stretches_.empty() && stretches_.back().reason == SlowdownReason::kStartHold) {
        stretches_.back().t1 = t + h_;
        stretches_.back().lost += h_;
      } else {
        stretches_.push_back({SlowdownReason::kStartHold, -1, 0.0, 0.0, t, t + h_, h_});
      }
      return;
    }
    // Run time minus planned time t0 advanced, both ends on the plan's own time scale (the
    // controller's nominal may be the braking-margin version, whose t differs).
    const double dt_run = f.end_reached ? st.end_time_in_period_s : h_;
    const double t_next = f.end_reached ? plan_.nominal.traverse_time_s() : plan_.nominal.at(pvc.sigma()).t;
    const double lost = dt_run - (t_next - plan_.nominal.at(st.sigma).t);
    const auto [reason, joint] = slowdown_cause(st, pvc, plan_.nominal);
    if (joint >= 0) res.time_lost_per_joint_s[joint] += lost;
    if (!stretches_.empty() && stretches_.back().reason == reason && stretches_.back().joint == joint) {
      stretches_.back().s1 = pvc.sigma();
      stretches_.back().t1 = t + dt_run;
      stretches_.back().lost += lost;
    } else {
      stretches_.push_back({reason, joint, st.sigma, pvc.sigma(), t, t + dt_run, lost});
    }
  }

  /// Merges nearby stretches of the same cause; the biggest losses first.
  void finish(TrackingResult& res) const {
    std::vector<Stretch> merged;
    for (const Stretch& s : stretches_) {
      bool done = false;
      for (Stretch& m : merged) {
        if (m.reason == s.reason && m.joint == s.joint && s.s0 - m.s1 <= kMergeGap) {
          m.s1 = std::max(m.s1, s.s1);
          m.t1 = std::max(m.t1, s.t1);
          m.lost += s.lost;
          done = true;
          break;
        }
      }
      if (!done) merged.push_back(s);
    }
    std::sort(merged.begin(), merged.end(), [](const Stretch& a, const Stretch& b) { return a.lost > b.lost; });
    for (const Stretch& m : merged) {
      if (res.slowdowns.size() >= kMaxSlowdowns || !(m.lost > 0.0)) break;
      res.slowdowns.push_back({m.reason, m.joint, m.s0, m.s1, m.t0, m.t1, m.lost});
    }
  }

 private:
  struct Stretch {
    SlowdownReason reason;
    int joint;
    double s0, s1, t0, t1, lost;
  };
  static constexpr double kMergeGap = 0.01;
  static constexpr std::size_t kMaxSlowdowns = 10;
  const TrackingPlan& plan_;
  double h_;
  std::vector<Stretch> stretches_;
};

TrackingSample make_sample(double t, const PvcStep& st, const Eigen::VectorXd& q, const Eigen::VectorXd& qd) {
  TrackingSample sample;
  sample.t_s = t;
  sample.sigma = st.sigma;
  sample.sigma_dot = st.sigma_dot;
  sample.sigma_ddot = st.sigma_ddot;
  sample.bound_min = st.bound_min;
  sample.bound_max = st.bound_max;
  sample.command = st.command;
  sample.lambda = st.lambda;
  sample.x_ref = st.x_ref;
  sample.model_residual = st.model_residual;
  sample.t_nominal = st.t_nominal;
  sample.q = q;
  sample.qd = qd;
  sample.q_ref = st.q_ref;
  sample.qd_ref = st.qd_ref;
  sample.tau = st.tau;
  sample.at_limit = st.at_limit;
  sample.upper = st.upper;
  sample.lower = st.lower;
  sample.flags = st.flags;
  return sample;
}

}  // namespace

// --- run_tracking ------------------------------------------------------------------------

TrackingResult run_tracking(const TrackingPlan& plan, const TorqueModel& controller_model,
                            Plant& plant, const TrackingOptions& options,
                            const TrackingObserver& observer) {
  const int n = plan.path.dof();
  if (n <= 0) fail("plan.path", "empty path");
  if (plant.dof() != n) fail("plant", "dof differs from the path's");
  if (plant.control() != plan.control) {
    fail("plant", std::string("takes ") + to_string(plant.control()) + " commands, the plan is for " +
                      to_string(plan.control));
  }
  const double h = options.pvc.period_s;
  const double dt = plant.step_s();
  if (!(dt > 0.0)) fail("plant.step_s", "must be > 0");
  const double ratio = h / dt;
  const long substeps = std::lround(ratio);
  if (substeps < 1 || std::abs(ratio - static_cast<double>(substeps)) > 1e-9 * ratio) {
    fail("pvc.period_s", "must be a whole multiple of the plant step (" + fmt("%g", dt) + " s)");
  }
  if (options.path_samples < 2) fail("path_samples", "must be >= 2");
  if (!(options.at_limit_tolerance >= 0.0)) fail("at_limit_tolerance", "must be >= 0");

  PathVelocityController pvc(plan.path, plan.nominal, controller_model, options.pvc);

  TrackingResult res;
  res.planned_time_s =
      plan.planned_time_s > 0.0 ? plan.planned_time_s : plan.nominal.traverse_time_s();
  res.pure_time_s = plan.pure_time_s;
  res.true_model_time_s = plan.true_model_time_s;
  res.max_tracking_error_rad.setZero(n);
  res.time_lost_per_joint_s.setZero(n);
  const double max_time =
      options.max_time_s > 0.0 ? options.max_time_s : 3.0 * res.planned_time_s + 2.0;

  // Cartesian figures with the robot's kinematics (their own copy: no shared state).
  const auto* kin_src = options.kinematics != nullptr ? options.kinematics
                                                      : dynamic_cast<const RigidBodyModel*>(&controller_model);
  std::optional<DeviationFigures> deviation;
  if (kin_src != nullptr) deviation.emplace(plan, *kin_src, options);

  PeriodMetrics metrics(n, h, pvc, options);
  res.planned_limit_fraction = planned_limit_fraction(plan, controller_model, metrics.limits());
  EventLog events(res, options.max_events);
  EventDetector detector;
  SlowdownLedger ledger(plan, h);

  const double t_start = plant.time_s();
  double t_now = 0.0;
  Eigen::VectorXd q(n), qd(n), q_end = plan.path.evaluate(1.0).q;
  bool stop_sent = false;
  std::optional<double> stop_since_s;  // when sigma_dot reached 0 after a stop request
  res.status = TrackingStatus::kTimeout;

  while (true) {
    t_now = plant.time_s() - t_start;
    q = plant.q();
    qd = plant.qd();
    if (!q.allFinite() || !qd.allFinite()) {
      res.status = TrackingStatus::kDiverged;
      res.message = "plant state became non-finite at t = " + fmt("%.4f", t_now) + " s";
      break;
    }
    if (res.reached_end) {
      const bool settled = (q - q_end).cwiseAbs().maxCoeff() < options.settle_position_tol_rad &&
                           qd.cwiseAbs().maxCoeff() < options.settle_velocity_tol_rad_s;
      if (settled) {
        res.settle_time_s = t_now;
        break;
      }
      if (t_now - res.traverse_time_s >= options.settle_timeout_s) break;
    }
    if (stop_sent && pvc.finished() && !res.reached_end) {
      // A controlled stop: sigma_dot is 0 and the reference holds f(sigma). The robot lags
      // its reference, so it is still moving (a joint at 0.26 rad/s in an outside check): the
      // run goes on until it is at rest (every |qd| below the settle tolerance), or for
      // settle_timeout_s. At rest, not at f(sigma): after an e-stop the drives hold the robot
      // where it was, and the run ends once it stands still there.
      if (!stop_since_s) stop_since_s = t_now;
      const bool settled = qd.cwiseAbs().maxCoeff() < options.settle_velocity_tol_rad_s;
      if (settled || t_now - *stop_since_s >= options.settle_timeout_s) {
        res.status = TrackingStatus::kStopped;
        res.message = "controlled stop at sigma = " + fmt("%.6f", pvc.sigma());
        if (settled) {
          res.settle_time_s = t_now;
        } else {
          res.message += ", not settled within " + fmt("%g", options.settle_timeout_s) + " s";
        }
        break;
      }
    }
    if (t_now >= max_time) {
      res.message = "sigma = " + fmt("%.6f", pvc.sigma()) + " after " + fmt("%.3f", t_now) +
                    " s: the end was not reached";
      break;
    }

    metrics.measured(q, res);
    const bool was_at_end = pvc.reached_end();
    const double sigma_now = pvc.sigma();
    const PvcStep& st = pvc.step(q, qd);

    metrics.commanded(st, !was_at_end, t_now, events, res);
    detector.observe(t_now, st, pvc.lambda(), pvc.lambda_joint(), events);
    if (!was_at_end) ledger.add(t_now, st, pvc, res);

    if (st.flags.end_reached && !res.reached_end) {
      res.reached_end = true;
      res.status = TrackingStatus::kReachedEnd;
      res.traverse_time_s = t_now + st.end_time_in_period_s;
      res.end_speed = st.end_speed;
    }

    // Log sample (also what the observer sees).
    const bool want_sample = options.keep_log || static_cast<bool>(observer);
    TrackingSample sample = want_sample ? make_sample(t_now, st, q, qd) : TrackingSample{};
    // The deviation at the start of the period (also the first sample of the 1 kHz series).
    if (deviation) deviation->measure(q, t_now, sigma_now, &sample.tcp_m, &sample.deviation_m);

    plant.command(st.tau);
    for (long k = 0; k < substeps; ++k) {
      plant.step();
      if (deviation && k + 1 < substeps) {
        const Eigen::VectorXd& qk = plant.q();
        if (qk.allFinite()) deviation->measure(qk, plant.time_s() - t_start, sigma_now);
      }
    }

    const TrackingSample* seen = &sample;
    if (options.keep_log) {
      res.log.push_back(std::move(sample));
      seen = &res.log.back();
    }
    // The observer sees every period, the stop's too (its pacing and telemetry go on); what
    // it answers counts until it has asked for the stop.
    if (observer && !observer(*seen) && !stop_sent) {
      pvc.request_stop();
      stop_sent = true;
    }
  }

  res.run_time_s = plant.time_s() - t_start;
  res.lambda_final = pvc.lambda();
  res.counters = pvc.counters();
  metrics.finish(res);
  if (deviation) deviation->finish(options, res);
  ledger.finish(res);
  return res;
}

}  // namespace optrack::engine
