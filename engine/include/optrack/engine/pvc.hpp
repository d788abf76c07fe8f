#pragma once
// Path Velocity Control (Dahl & Nielsen 1989/1990; paper §5, eqs. 15-18; docs/method.md §5).
// One call of PathVelocityController::step() is one control period h:
// from the measured joint state it picks the path acceleration sigma_ddot inside the
// torque-feasible interval, integrates the path coordinate sigma and returns the torque to
// apply for the next h together with everything a control engineer wants to plot.
//
// Pure numerics: no I/O, clocks, threads or printing. With a RigidBodyModel, step() does not
// allocate once the controller is constructed (all scratch vectors are members; checked by
// pvc_test), so it can run in a real-time loop; other TorqueModels allocate in their
// inverse_dynamics. One controller instance serves one tracking run; it is not thread-safe.
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cstddef>
#include <memory>
#include <vector>

#include "optrack/engine/path.hpp"
#include "optrack/engine/problem.hpp"
#include "optrack/engine/torque_model.hpp"

namespace optrack::engine {

class RigidBodyModel;

/// The nominal (planned) speed profile stored against path position (docs/method.md §5.1):
/// x0(s) = sdot^2 piecewise linear through the nodes, u0(s) = sddot piecewise constant on each
/// interval with u0 = x0'/2 *exactly* (u is recomputed from x, never taken from a solver's
/// collocation values: an inconsistent pair sets feed-forward against feedback and gives a
/// steady speed offset). t0(s) is the exact time of the piecewise-linear x0,
/// t_{k+1} = t_k + 2 ds / (sqrt(x_k) + sqrt(x_{k+1})) (docs/method.md §1.2).
class NominalProfile {
 public:
  NominalProfile() = default;
  /// s: strictly increasing from 0 to 1 (>= 2 nodes); x: same size, finite, >= 0, and no
  /// interval with x = 0 at both ends (the time would be infinite). Throws
  /// std::invalid_argument naming the argument.
  NominalProfile(std::vector<double> s, std::vector<double> x);
  /// From a solver profile (only its s and x are used, see above).
  static NominalProfile from_profile(const Profile& profile);

  struct Point {
    double x = 0.0;  ///< x0(s) = sdot^2 [1/s^2]
    double u = 0.0;  ///< u0(s) = sddot on the interval holding s [1/s^2]
    double t = 0.0;  ///< t0(s), planned time at s [s]
  };
  /// Evaluates at s (clamped to [0, 1]). `hint` caches the interval index between calls (s
  /// usually moves forward by less than one interval); any value is accepted. A node belongs
  /// to the interval that starts there (the last node to the last interval).
  Point at(double s, std::size_t& hint) const;
  Point at(double s) const;

  /// The constant sddot that, held for a period h from (s, sdot), ends the period exactly at
  /// sdot(h)^2 = lambda x0(s(h)) + offset (kinks of x0 inside the period included; beyond
  /// s = 1 the last interval is extended). -inf if no such sddot exists with sdot(h) >= 0.
  /// Used by the PVC so that the reference never moves further above the curve inside a
  /// period than it already is (pvc.cpp, "landing cap").
  double landing_acceleration(double s, double sdot, double h, double lambda, double offset,
                              std::size_t hint) const;

  /// The same profile with a braking margin m in [0, 1): every braking stretch (u0 < 0) is
  /// replaced by one that decelerates at (1 - m) of the nominal's rate into the same end
  /// state, and is entered earlier along a line of that deceleration, so that
  /// x(s) = min(x0(s), x(s + ds) + 2 d ds) backwards from s = 1, with d = (1 - m)|u0| on
  /// braking intervals and the d of the next braking interval elsewhere. The result is
  /// <= x0, continuous, consistent (u = x'/2), and leaves m of the dynamic torque of every
  /// braking phase to the inner loop's feedback (PvcOptions::braking_margin).
  NominalProfile with_braking_margin(double m) const;

  /// Rebuilds this profile in place as the PVC's reference (no allocation once it has
  /// base's size): x_A = kappa_k x0 at node k (kappa in (0, 1], one per node), then
  /// x(s) = min(x_A(s), x(s + ds) + 2 d ds) backwards from s = 1, with d the deceleration of
  /// the next braking interval (u0 < 0) carried backwards, min(kappa_k, kappa_k+1) |u0|, so
  /// that every braking stretch is entered in time to decelerate at its scaled rate. With
  /// kappa = lambda everywhere the result is lambda x0 exactly.
  void assign_scaled(const NominalProfile& base, const std::vector<double>& kappa);

  double traverse_time_s() const { return t_.empty() ? 0.0 : t_.back(); }
  double x_max() const { return x_max_; }
  bool empty() const { return s_.empty(); }
  const std::vector<double>& s() const { return s_; }
  const std::vector<double>& x() const { return x_; }
  const std::vector<double>& u() const { return u_; }  ///< per interval (size nodes - 1)
  const std::vector<double>& t() const { return t_; }

 private:
  std::size_t locate(double s, std::size_t hint) const;
  std::vector<double> s_, x_, u_, t_;
  double x_max_ = 0.0;
};

/// Internal tracking controller, written as tau = beta1 sigma_ddot + beta2 (paper §5;
/// docs/method.md §5.2). Both forms contain the full model feed-forward (inertia, Coriolis,
/// gravity, friction) and PID on the joint errors e = q_ref - q, e_dot = qd_ref - qd.
enum class InnerLoop {
  /// Computed torque (the default): beta1 = M(q) f'(sigma),
  /// beta2 = M(q) (f'' sigma_dot^2 + kp e + kv e_dot + ki int e) + C(q, qd) qd + g(q) + F,
  /// at the *measured* state, except that Coulomb friction is compensated with the sign of
  /// the reference velocity (F = Fv qd + Fc sign(qd_ref), rigid-body models). With an exact
  /// model the joint errors obey e'' + kv e' + kp e + ki int e = 0, whatever the configuration.
  kComputedTorque,
  /// PD + feed-forward: beta1 = M(q_ref) f', beta2 = ID(q_ref, qd_ref, f'' sigma_dot^2) +
  /// Kp e + Kv e_dot + Ki int e with per-joint gains in torque units. Closer to an industrial
  /// servo (the feed-forward depends on the reference only).
  kPdFeedForward,
};

/// Adaptive path-velocity scaling lambda in [lambda_min, 1] (docs/method.md §5.5; Dahl &
/// Nielsen's exact law is not available to us). The reference is x_r = lambda x0,
/// u_r = lambda u0 (a local time scaling by 1/sqrt(lambda), Hollerbach 1984).
enum class LambdaLaw {
  kNone,  ///< lambda = 1 always
  /// "ratio" law (recommended, docs/method.md §5.5) with a margin m = LambdaOptions::margin. With
  /// r = sigma_dot^2 / x0(sigma), the squared speed reached relative to the nominal's:
  ///  - cut: while a *torque* bound is the upper sigma_ddot bound and clips the command (a
  ///    velocity or acceleration cap says nothing about the dynamics), x0(sigma) >=
  ///    min_x_fraction * max x0 and r < lambda (1 - m):  lambda <- max(lambda_min, r (1 - m));
  ///  - recover: while no bound clips, the command has a headroom of at least m |u_ref| to the
  ///    upper bound, the nominal does not brake and is itself torque-limited there
  ///    (LambdaOptions::recovery_band):  lambda <- lambda + h gamma_up (1 - lambda).
  /// Without the margin (the plain law, m = 0) lambda settles at the reachable ratio, e.g.
  /// 1/k for a k times heavier robot, and the lambda-scaled braking curves then need *exactly*
  /// the true braking capability: the reference rises above the braking curve and arrives at
  /// the end with speed (docs/method.md §6.3). With the margin, lambda settles between
  /// r/(1+m) and r (1-m), which leaves about m of the dynamic torque for feedback while
  /// braking; an exact model (r within m of 1) never cuts, so lambda stays 1.
  kRatio,
  /// "rate" law: lambda_dot = -cut_rate while the upper bound clips, recovery as for kRatio
  /// (without the headroom condition). Ratchets lambda down on a time-optimal nominal
  /// (docs/method.md §5.5); kept for comparison.
  kRate,
};

/// "ratio" | "rate" | "none".
const char* to_string(LambdaLaw law);

struct LambdaOptions {
  LambdaLaw law = LambdaLaw::kRatio;
  double lambda_min = 0.2;           ///< floor of lambda, in (0, 1]
  /// Recovery gamma_up [1/s]: lambda -> 1 with time constant 1/gamma_up while unsaturated.
  /// Slow on purpose (docs/method.md §5.5, rule 3): 0.5/s is a 2 s time constant, about a
  /// third of the paper's 6.5 s path.
  double recovery_rate_per_s = 0.5;
  double cut_rate_per_s = 0.5;       ///< gamma_dn [1/s] of the rate law
  /// Margin m of the ratio law, in [0, 0.5): dead band of the cut and braking reserve (see
  /// kRatio). 0.03 leaves 3 % of the dynamic torque for feedback after a cut
  /// (docs/method.md §6.3).
  double margin = 0.03;
  /// The ratio sigma_dot^2 / x0 is ill-conditioned where x0 -> 0 (start and end of the path,
  /// docs/method.md §5.5, rule 4): cuts only where x0 >= min_x_fraction * max x0.
  double min_x_fraction = 0.02;
  /// lambda is frozen (no cut, no recovery) for sigma > 1 - freeze_distance (rule 4).
  double freeze_distance = 0.02;
  /// Recover also where the nominal brakes (u0 < 0). Off by default: raising lambda while
  /// braking raises the braking curve lambda x0 under the reference and demands more
  /// deceleration than the nominal has (docs/method.md §5.5, rule 2).
  bool recover_while_braking = false;
  /// Recover only where the nominal itself is torque-limited: its torque on the interval (the
  /// controller's model at the interval midpoint) within this fraction of the half range of
  /// tau~; 1 = recover anywhere (why: docs/method.md §5.5, measured in §6.3).
  double recovery_band = 0.1;
  /// Ratio law: cut only after this many consecutive periods (>= 1) in which a torque bound
  /// clipped the command *and* the clipping joint's model residual (PvcStep::model_residual,
  /// per joint) exceeded model_error_threshold (docs/method.md §5.5, measured in §6.3).
  int cut_after_periods = 2;
  /// 0 = no evidence needed (the plain ratio law).
  double model_error_threshold = 0.03;
  /// Time constant [s] of the low-pass filtered, signed model-residual torque per joint
  /// (the torque the model does not explain: an unmodelled payload's gravity, friction
  /// error). Its magnitude is taken off both sides of each joint's budget when the reference
  /// is scaled (PathVelocityController::update_kappa), so that a static error on a joint that
  /// did not cause the cut still finds its torque.
  double residual_filter_s = 0.05;
};

/// End-of-path handling (docs/method.md §5.6, an easy-to-miss stall). All three remedies are
/// on by default; each can be switched off to reproduce the stall (regression tests).
struct EndOptions {
  /// Where the nominal brakes (u0 < 0) and the reference is below its braking curve
  /// (sigma_dot^2 < lambda x0), weight the braking feed-forward by sigma_dot^2 / (lambda x0):
  ///   v = lambda u0 * min(1, sigma_dot^2 / (lambda x0)) + (alpha/2) (lambda x0 - sigma_dot^2).
  /// The speed error then decays at least as fast in path length as with the plain law
  /// (de_x/dsigma = -(alpha + 2|u0|/x0) e_x instead of -alpha e_x, docs/method.md §5.3), and a
  /// reference that has come to rest short of the end gets v = (alpha/2) lambda x0 > 0
  /// instead of the negative lambda u0 (1 - alpha (1 - sigma)) that stalls it.
  /// Unchanged on and above the braking curve, and never applied while accelerating.
  bool weight_braking_feedforward = true;
  /// Remedy (ii): while sigma < 1 and sigma_dot < creep_speed, sigma_ddot >= creep_accel
  /// (still clipped to the torque bound). Safety net for what the weighting cannot reach
  /// (e.g. lambda x0 rounding to 0 just before the end). 0 disables it.
  double creep_speed_per_s = 1e-3;    ///< [1/s]
  double creep_accel_per_s2 = 0.05;   ///< [1/s^2]
  /// Remedy (i): snap to sigma = 1, sigma_dot = 0 once 1 - sigma < snap_distance and
  /// sigma_dot < creep_speed. The reference then jumps by at most |f'(1)| snap_distance.
  double snap_distance = 1e-5;
};

struct PvcOptions {
  double period_s = 0.004;  ///< control period h [s] (ABB external control: 4 ms)
  /// alpha of eq. (18) [1 per unit path length]: the squared-speed error decays as
  /// exp(-alpha * distance) (docs/method.md §5.3). Keep alpha * max(sigma_dot) * h <~ 0.2.
  double alpha = 20.0;
  /// Hard joint torque limits [N m] (dof entries, min < max; +-inf allowed).
  Eigen::VectorXd torque_min, torque_max;
  /// Torque reserve as a fraction of each joint's half range, in [0, 1): the sigma_ddot
  /// bounds use tau~ = mid +- (1 - reserve) half_range (paper eqs. 15-17). With the
  /// computed-torque inner loop the commanded torque is inside tau~ by construction; the
  /// reserve buys margin for what happens between samples and for a black-box inner
  /// controller, at the price of speed (docs/method.md §5.8).
  double torque_reserve = 0.0;
  InnerLoop inner_loop = InnerLoop::kComputedTorque;
  /// Computed-torque gains [1/s^2], [1/s], [1/s^3], the same for every joint unless
  /// joint_kp/kv/ki are given. Default: a triple pole at -30 rad/s of s^3 + kv s^2 + kp s +
  /// ki (kv = 3w, kp = 3w^2, ki = w^3): w h = 0.12 at 4 ms, 0.36 at 12 ms (docs/method.md
  /// §5.2, measured in §6.3). The integral removes the static error of an unmodelled
  /// payload's gravity.
  double kp = 2700.0;
  double kv = 90.0;
  double ki = 27000.0;
  /// Per-joint computed-torque gains (dof entries each, or empty = kp/kv/ki for all). Useful
  /// where friction is large against the joint's inertia (a robot's wrist): the gains act in
  /// acceleration units, so their torque is M_ii times smaller there.
  Eigen::VectorXd joint_kp, joint_kv, joint_ki;
  /// |ki * int e| is limited to this per joint [rad/s^2] (anti-windup, together with freezing
  /// the integral while the torque is clamped or the bounds cross).
  double integral_limit_rad_s2 = 50.0;
  /// PD + feed-forward gains per joint [N m/rad], [N m s/rad], [N m/(rad s)] (kPdFeedForward
  /// only; sizes dof, ki may be empty = 0). The integral torque is limited to 10 % of the
  /// joint's half range.
  Eigen::VectorXd pd_kp, pd_kv, pd_ki;
  /// Optional joint velocity [rad/s] and acceleration [rad/s^2] limits of the reference
  /// (dof entries each, or empty = none; +inf entries allowed). They only cap sigma_ddot from
  /// above (the reference never goes faster than the plan allowed; braking is never limited
  /// by them), and rank below the torque limits: dropped for a step (and flagged) if they
  /// leave no torque-feasible sigma_ddot.
  Eigen::VectorXd velocity_limit, acceleration_limit;
  LambdaOptions lambda;
  EndOptions end;
  /// Start from rest: sigma is held at 0 (sigma_ddot = 0) until every |e_i| < start_tolerance
  /// and |e_dot_i| < start_velocity_tolerance (docs/method.md §5.6: a robot that does not start
  /// on f(0) makes the bounds cross). The hold ends for good once the path has started.
  double start_tolerance_rad = 1e-3;
  double start_velocity_tolerance_rad_s = 1e-2;
  /// |beta1_i| <= beta1_epsilon * (half range of joint i) counts as "sigma_ddot does not
  /// act on joint i" (docs/method.md §5.4).
  double beta1_epsilon = 1e-9;

  /// Braking margin m of the nominal (NominalProfile::with_braking_margin), in [0, 0.5):
  /// the braking phases of the nominal are slowed to (1 - m) of their deceleration, armed by
  /// the first lambda cut and switched in once the reference is not above the lowered curve
  /// (docs/method.md §5.7, measured in §6.3).
  double braking_margin = 0.05;
  /// Use the braking margin from the start, not only after a lambda cut.
  bool braking_margin_always = false;
  /// Add the filtered model residual (LambdaOptions::residual_filter_s) to beta2: a
  /// disturbance observer that feeds the torque the model does not explain forward, inside
  /// the torque bounds (the sigma_ddot interval is computed with it, so the commanded torque
  /// still never leaves the limits).
  bool disturbance_compensation = true;
  /// Coulomb feed-forward Fc tanh(qd_ref / v) with this v [rad/s] (the friction law of the
  /// robot format, docs/robot-format.md); 0 = Fc sign(qd_ref). With the sign, a joint whose
  /// reference barely moves gets the full Fc flipping with every tiny reversal, and a slow
  /// joint more than a smooth friction takes: at 5 % speed on the paper's path the IRB140's
  /// wrist hunted +-3 mrad (docs/method.md §6.4).
  double coulomb_smoothing_rad_s = 0.01;

  /// Throws std::invalid_argument naming the field. dof = expected vector size.
  void validate(int dof) const;
};

/// What happened in one step (all false on a plain unsaturated step).
struct PvcFlags {
  bool clipped_upper = false;     ///< the upper bound reduced the command (accelerating side)
  bool clipped_lower = false;     ///< the lower bound raised the command (braking side)
  bool crossed = false;           ///< torque bounds crossed with the full feedback (docs/method.md §5.4)
  /// The feedback on the joint errors was scaled down (PvcStep::feedback_scale < 1) so that
  /// the torque rows and the speed caps meet (docs/method.md §5.4).
  bool feedback_reduced = false;
  bool torque_clamped = false;    ///< tau clamped to tau~ (safety net when nothing is feasible, counted)
  bool guard_overridden = false;  ///< torque needs sigma_ddot < -sigma_dot/h: sigma stops within h
  bool singular_out_of_range = false;  ///< a joint with beta1 ~ 0 has beta2 outside tau~
  bool kinematic_conflict = false;  ///< velocity/acceleration limits dropped for this step
  bool creeping = false;          ///< end remedy (ii) raised the command
  /// Held at sigma = 0 until on the path: sigma_ddot = 0 and tau = beta2 (the inner loop
  /// regulates to f(0)), clamped to the hard limits if it must be (then torque_clamped too).
  bool start_hold = false;
  bool stopping = false;          ///< controlled stop requested
  bool end_reached = false;       ///< sigma reached 1 during this step
  bool end_snap = false;          ///< ... by the snap of remedy (i), or arriving with speed
  bool finished = false;          ///< at the end (or stopped) before the step: holding
};

/// Counts of the flags over a run (one per step in which the flag was set).
struct PvcCounters {
  long steps = 0;
  long clipped_upper = 0, clipped_lower = 0, crossed = 0, torque_clamped = 0, feedback_reduced = 0;
  long guard_overridden = 0, singular_out_of_range = 0, creeping = 0, start_hold = 0;
  long kinematic_conflict = 0;
  long lambda_cuts = 0;  ///< steps in which lambda was lowered
};

/// What set one end of a step's sigma_ddot interval (PvcStep::upper, PvcStep::lower).
struct BoundSource {
  enum class Kind {
    kNone,          ///< no bound on that side, or the no-reverse guard sigma_ddot >= -sigma_dot / h
    kJoint,         ///< joint `joint`'s bound on the control signal (eqs. 15-17): its torque
                    ///< limit, or its velocity-reference bound U in that mode
    kAcceleration,  ///< joint `joint`'s acceleration limit of the reference
    kSpeedCap,      ///< joint `joint`'s velocity limit (the speed cap at the end of the period)
  };
  Kind kind = Kind::kNone;
  int joint = -1;  ///< 0-based; -1 for kNone

  static BoundSource none() { return {}; }
  static BoundSource of_joint(int i) { return {Kind::kJoint, i}; }
  /// A velocity or acceleration limit of the reference: the path's, not one joint's dynamics.
  bool kinematic() const { return kind == Kind::kAcceleration || kind == Kind::kSpeedCap; }
  /// The joint whose control-signal bound it is, -1 for every other kind (what slowdowns,
  /// events and lambda cuts attribute time and causes to).
  int dynamic_joint() const { return kind == Kind::kJoint ? joint : -1; }
  bool operator==(const BoundSource&) const = default;
};
/// Wire name: "none", "joint", "acceleration", "speed_cap".
const char* to_string(BoundSource::Kind kind);

/// The record of one step. Vectors have dof entries.
struct PvcStep {
  double sigma = 0.0;          ///< path coordinate at the start of the step [-]
  double sigma_dot = 0.0;      ///< [1/s]
  double sigma_ddot = 0.0;     ///< chosen sigma_ddot, held for the period [1/s^2]
  double command = 0.0;        ///< v of eq. (18) before saturation [1/s^2]
  double bound_min = 0.0;      ///< sigma_ddot bounds used (guard applied; widened if crossed)
  double bound_max = 0.0;
  double torque_bound_min = 0.0;  ///< raw torque bounds (eqs. 15-17); may be crossed
  double torque_bound_max = 0.0;
  /// If crossed: the smallest normalised excess w (fraction of half range) of the chosen
  /// torque over tau~ (the min-max choice of docs/method.md §5.4); 0 otherwise.
  double crossing_excess = 0.0;
  /// The share s in [0, 1] of the feedback on the joint errors (PID terms of beta2 and of the
  /// joints' predicted accelerations) that this step used: 1 unless the torque rows and the
  /// speed caps cross with the full feedback; then the largest s at which they meet (0 and the
  /// least crossing if none does; docs/method.md §5.4).
  double feedback_scale = 1.0;
  double lambda = 1.0;         ///< lambda used in this step
  double x_ref = 0.0;          ///< lambda x0(sigma) [1/s^2]
  double u_ref = 0.0;          ///< lambda u0(sigma) [1/s^2]
  double t_nominal = 0.0;      ///< t0(sigma) [s]
  /// What set the upper / lower end of [bound_min, bound_max].
  BoundSource upper, lower;
  Eigen::VectorXd q_ref, qd_ref, qdd_ref;  ///< f(sigma), f' sigma_dot, f' sigma_ddot + f'' sigma_dot^2
  Eigen::VectorXd error;       ///< q_ref - q at the start of the step [rad]
  Eigen::VectorXd tau;         ///< commanded torque for this period [N m]
  Eigen::VectorXd beta1, beta2;  ///< [N m s^2], [N m]
  /// Per joint: +1 commanded at its upper reserve-reduced limit tau~max, -1 at tau~min
  /// (within 1e-6 of the half range), 0 otherwise.
  Eigen::VectorXi at_limit;
  PvcFlags flags;
  /// When flags.end_reached: time into the period at which sigma reached 1 [s], and the
  /// path speed it arrived with [1/s] (0 for a smooth arrival).
  double end_time_in_period_s = 0.0;
  double end_speed = 0.0;
  /// Model residual of the previous period (LambdaOptions::model_error_threshold): max over
  /// joints of |tau_held - ID(q_mean, qd_mean, (qd - qd_prev) / h)| / half range; 0 on the
  /// first step after a reset.
  double model_residual = 0.0;
};

class PathVelocityController {
 public:
  /// The controller keeps its own copies of the path, the nominal and a clone of `model`
  /// (no state is shared with the caller's objects, nor with any plant). Throws
  /// std::invalid_argument on inconsistent sizes or invalid options.
  PathVelocityController(JointPath path, NominalProfile nominal, const TorqueModel& model,
                         PvcOptions options);

  /// Back to sigma = 0, sigma_dot = 0, lambda = 1, counters and integrators cleared.
  void reset() { reset(0.0, 0.0, 1.0); }
  /// Restart at a given path state (e.g. resuming mid-path, or a test starting off the
  /// nominal speed): sigma in [0, 1], sigma_dot >= 0 [1/s], lambda in [lambda_min, 1].
  /// Anywhere but at rest on sigma = 0 the start hold is skipped. Throws on invalid values.
  void reset(double sigma, double sigma_dot, double lambda);
  /// One control period: q, qd measured at the start of the period [rad], [rad/s]. Returns
  /// the step record (valid until the next call); apply record.tau for the period.
  const PvcStep& step(const Eigen::Ref<const Eigen::VectorXd>& q,
                      const Eigen::Ref<const Eigen::VectorXd>& qd);
  /// Controlled stop along the path: from the next step sigma_ddot is the largest
  /// deceleration the torque bounds allow until sigma_dot = 0, then sigma is held.
  void request_stop() { stop_requested_ = true; }

  double sigma() const { return sigma_; }
  double sigma_dot() const { return sigma_dot_; }
  double lambda() const { return lambda_; }
  bool reached_end() const { return at_end_; }
  /// At the end, or stopped after request_stop(): the controller holds f(sigma).
  bool finished() const { return at_end_ || (stop_requested_ && sigma_dot_ == 0.0); }
  /// Joint that caused the last lambda cut (-1 if lambda was never cut).
  int lambda_joint() const { return lambda_joint_; }
  const PvcCounters& counters() const { return counters_; }
  const PvcOptions& options() const { return options_; }
  /// The nominal in use: the given one, or its braking-margin version once switched in.
  const NominalProfile& nominal() const { return active(); }
  bool braking_margin_active() const { return margin_active_; }
  const JointPath& path() const { return path_; }
  int dof() const { return n_; }
  /// Reserve-reduced limits tau~ [N m].
  const Eigen::VectorXd& reduced_torque_min() const { return tau_lo_; }
  const Eigen::VectorXd& reduced_torque_max() const { return tau_hi_; }

 private:
  void inverse_dynamics(const Eigen::VectorXd& q, const Eigen::VectorXd& qd,
                        const Eigen::VectorXd& qdd, Eigen::VectorXd& tau) const;
  void compute_betas(const Eigen::Ref<const Eigen::VectorXd>& q,
                     const Eigen::Ref<const Eigen::VectorXd>& qd);
  void torque_bounds(const Eigen::VectorXd& beta2, double& lo, double& hi, BoundSource& lo_src,
                     BoundSource& hi_src, bool* singular_out = nullptr) const;
  void speed_cap_rows(const Eigen::VectorXd& qd);
  double speed_cap(double s, int& joint) const;
  double feasibility_gap(double s);
  static double sign(double v);
  double coulomb_direction(double qd_ref) const;
  double min_max_excess(double& lo, double& hi, BoundSource& lo_src, BoundSource& hi_src) const;
  void kinematic_bounds(double s, double& lo, double& hi);
  void update_lambda(double x0, double u0);
  void integrate();

  const NominalProfile& active() const { return margin_active_ ? braked_ : nominal_; }

  JointPath path_;
  NominalProfile nominal_;
  NominalProfile braked_;  // nominal_ with the braking margin (same nodes: hints are shared)
  // The reference lambda-scaled from active() (NominalProfile::assign_scaled), the lambda and
  // nominal it was built for, and a scratch copy for the braking-margin switch-in test.
  NominalProfile reference_, trial_;
  double reference_lambda_ = 1.0;
  bool reference_margin_ = false;
  // Per interval of the nominal, at its midpoint (interval-major, dof each): the gravity
  // torque tau_s = ID(q, 0, 0) and the rest of the torque of nominal_ / braked_ there; and the
  // per-node scales kappa of the reference (update_kappa).
  std::vector<double> int_static_, int_dynamic_, int_dynamic_braked_, kappa_;
  void update_kappa(bool braked);
  void refresh_reference(bool may_rebuild);
  std::unique_ptr<TorqueModel> model_;
  const RigidBodyModel* rigid_ = nullptr;  // model_ as RigidBodyModel (its Coulomb friction)
  PvcOptions options_;
  int n_ = 0;

  // State.
  double sigma_ = 0.0, sigma_dot_ = 0.0, lambda_ = 1.0;
  bool started_ = false, at_end_ = false, stop_requested_ = false, margin_active_ = false;
  int lambda_joint_ = -1;
  int clip_streak_ = 0;  // consecutive periods of a torque clip with model-error evidence
  bool have_prev_ = false;        // q_prev_/qd_prev_/tau_prev_ hold the last period
  Eigen::VectorXd q_prev_, qd_prev_, tau_prev_;
  Eigen::VectorXd resid_tau_;  // per joint: model residual of the last period / half range
  Eigen::VectorXd offset_;     // per joint: low-pass filtered signed residual torque [N m]
  std::size_t hint_ = 0;
  Eigen::VectorXd integral_;  // int e dt per joint [rad s]
  PvcCounters counters_;

  // Derived constants and scratch (sized once; step() does not allocate).
  Eigen::VectorXd tau_min_, tau_max_, tau_lo_, tau_hi_, half_range_;
  Eigen::VectorXd coulomb_;  // Fc of the rigid-body model (zeros for other models) [N m]
  Eigen::VectorXd kp_, kv_, ki_, z_max_;  // per-joint inner-loop gains and integral limits
  // Per nominal interval: max over joints of |tau - mid| / half range of tau~ of the nominal
  // itself (LambdaOptions::recovery_band).
  std::vector<float> nominal_usage_;
  PathPoint point_;
  PathPoint point_ahead_;  // f' one period ahead (velocity cap of kinematic_bounds)
  Eigen::VectorXd e_dot_, accel_, accel2_, tmp_, tmp2_, qd_zero_;
  Eigen::VectorXd joint_accel0_;  // the sigma_ddot-free part of the joints' commanded acceleration
  Eigen::VectorXd accel_fb_;      // its feedback part (PID on the joint errors) [rad/s^2]
  Eigen::VectorXd beta2_fb_;      // the feedback part of beta2 [N m]
  Eigen::VectorXd beta2_full_, beta2_s_;  // beta2 with the full / a scaled feedback
  // Speed caps of the step (speed_cap_rows): the reference's sigma_dot cap, and per joint
  // the sigma_ddot bound of its predicted speed, jc_base - s jc_slope (jc_on: applies).
  double sd_max_ = 0.0;
  int sd_max_joint_ = -1;
  double acc_hi_ = 0.0;
  int acc_joint_ = -1;
  Eigen::VectorXd jc_base_, jc_slope_;
  Eigen::VectorXi jc_on_;
  Eigen::VectorXd joint_speed_predicted_;  // the joints' speeds predicted for this period's end
  bool have_joint_prediction_ = false;
  // The speed-keeping clamp (clamp_keeping_speeds): M(q) at the period's start and middle,
  // the start's inverse, the slabs' rows and Dykstra's corrections; sized in the constructor.
  Eigen::MatrixXd mass_, mass_mid_, mass_inv_, rows_, corr_rows_;
  Eigen::LDLT<Eigen::MatrixXd> ldlt_;
  Eigen::VectorXd z_, z_prev_, row_hi_, row_lo_, z_lo_, z_hi_, corr_box_, fs_id0_, fs_id1_, fs_acc_,
      fs_y_, fs_q_, fs_qd_, fs_a0_, fs_dv_;
  void mass_at(const Eigen::VectorXd& q, const Eigen::VectorXd& qd, Eigen::MatrixXd& mass,
               Eigen::VectorXd& rest);
  void project_onto_speed_slabs();
  bool clamp_keeping_speeds(const Eigen::Ref<const Eigen::VectorXd>& q,
                            const Eigen::Ref<const Eigen::VectorXd>& qd);
  PvcStep step_;
};

}  // namespace optrack::engine
