#include "optrack/sim/tracking_run.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>

#include "optrack/sim/bullet_plant.hpp"
#include "optrack/sim/probe.hpp"
#include "optrack/sim/scene.hpp"

namespace optrack::sim {

const char* to_string(TrackingRunStatus status) {
  switch (status) {
    case TrackingRunStatus::kReachedEnd: return "reached_end";
    case TrackingRunStatus::kStopped: return "stopped";
    case TrackingRunStatus::kEstopped: return "estopped";
    case TrackingRunStatus::kTimeout: return "timeout";
    case TrackingRunStatus::kDiverged: return "diverged";
    case TrackingRunStatus::kError: return "error";
  }
  return "unknown";
}

namespace {

// At rest: every joint slower than this [rad/s] (EstopInfo::time_to_rest_s, the end of a hold).
constexpr double kRestSpeed_rad_s = 1e-2;
// The longest an e-stop's hold is simulated waiting for rest [s].
constexpr double kEstopHoldMax_s = 5.0;

// The Bullet robot seen by the tracking loop, with what only a simulation session adds:
// disturbance pulses (per physics step, since they are functions of time) and the e-stop
// (polled when the loop hands over a period's torque, i.e. once per control period, so it
// takes effect at the very next physics step). In velocity-reference mode the loop's signal
// is u [rad/s] for the robot's servo; torque pulses are refused for it (run_tracking_session)
// and the e-stop's hold is u = 0, which the servo brakes to within its torque limits.
// The robot is the embedded one or another engine::RobotInterface (TrackingRunOptions::robot,
// an EGM link: docs/egm.md §3); a robot's fault() is treated like an e-stop without its
// figures: from the next period on it is handed the hold signal and the session stops.
class SessionPlant final : public engine::Plant {
 public:
  /// `embedded` owned (the Bullet robot), or `external` borrowed.
  SessionPlant(std::unique_ptr<engine::RobotInterface> embedded, engine::RobotInterface* external,
               const TrackingRunOptions& o, const engine::RigidBodyModel& hold_model)
      : robot_(std::move(embedded)),
        inner_(external != nullptr ? *external : *robot_),
        disturbances_(o.disturbances),
        estop_(o.estop),
        mode_(o.estop_mode),
        hold_model_(hold_model.description(), hold_model.payload(), hold_model.options()) {
    const int n = inner_.dof();
    cmd_.setZero(n);
    total_.setZero(n);
  }

  int dof() const override { return inner_.dof(); }
  engine::ControlSignal control() const override { return inner_.control(); }
  double step_s() const override { return inner_.step_s(); }
  double time_s() const override { return inner_.time_s(); }
  const Eigen::VectorXd& q() const override { return inner_.q(); }
  const Eigen::VectorXd& qd() const override { return inner_.qd(); }

  void command(const Eigen::Ref<const Eigen::VectorXd>& u) override {
    if (!estopped_ && estop_ && estop_()) trigger();
    if (!estopped_ && !fault_) cmd_ = u;
  }

  void step() override {
    const double t = inner_.time_s();
    if (estopped_) {
      if (!effect_recorded_) {
        info_.effect_time_s = t;
        effect_recorded_ = true;
      }
      hold_torque(total_);
    } else if (fault_) {
      hold_torque(total_);
    } else {
      total_ = cmd_;
      for (const engine::TorquePulse& p : disturbances_) {
        if (t >= p.start_s && t < p.start_s + p.duration_s) total_ += p.torque_N_m;
      }
    }
    inner_.command(total_);
    inner_.step();
    if (!fault_) {
      fault_ = inner_.fault();
      if (fault_) q_hold_ = inner_.q();
    }
    if (estopped_) {
      const Eigen::VectorXd& qn = inner_.q();
      info_.motion_after_rad =
          std::max(info_.motion_after_rad, (qn - q_hold_).cwiseAbs().maxCoeff());
      if (std::isnan(rest_time_) && inner_.qd().cwiseAbs().maxCoeff() < kRestSpeed_rad_s) {
        rest_time_ = inner_.time_s() - info_.poll_time_s;
      }
    }
  }

  bool estopped() const { return estopped_; }
  /// Servo steps with a joint's torque saturated, summed over joints (velocity-reference mode).
  long long servo_saturated_steps() const {
    long long sum = 0;
    const auto* embedded = dynamic_cast<const BulletPlant*>(&inner_);
    if (embedded == nullptr) return 0;  // another robot's servo does not tell
    for (const long long k : embedded->scene().velocity_servo().flags().saturated_steps) sum += k;
    return sum;
  }
  /// The robot's fault, once it has reported one (it then gets the hold signal).
  const std::optional<std::string>& fault() const { return fault_; }
  /// The path supervision's stop (docs/tracking.md, "Path supervision"). In velocity-reference
  /// mode it is handled as the robot's own fault: u = 0 from the next period, the robot's servo
  /// brakes (a loop that left the path, e.g. on stale feedback, is not trusted to stop along
  /// it). In torque mode the computed-torque loop goes on and the PVC stops along the path: the
  /// brake-and-hold, which knows no unmodelled load, let a 20 kg payload sag to 21 mm where the
  /// supervised run had left the path by 2.
  void supervision_stop(std::string why) {
    if (fault_ || supervision_ || estopped_) return;
    if (inner_.control() == engine::ControlSignal::kVelocityReference) {
      fault_ = std::move(why);
      q_hold_ = inner_.q();
    } else {
      supervision_ = std::move(why);
    }
  }
  /// What stopped the session on the robot's side: its fault, or the supervision's stop.
  const std::optional<std::string>& stop_reason() const { return fault_ ? fault_ : supervision_; }
  void set_estop_sigma(double sigma) { info_.sigma = sigma; }
  EstopInfo info() const {
    EstopInfo i = info_;
    i.time_to_rest_s = rest_time_;
    return i;
  }

 private:
  void trigger() {
    estopped_ = true;
    info_.triggered = true;
    info_.poll_time_s = inner_.time_s();
    info_.speed_at_estop_rad_s = inner_.qd().cwiseAbs().maxCoeff();
    q_hold_ = inner_.q();
  }

  // Brake-and-hold: computed torque towards q_hold with a 50 rad/s double pole (fast against
  // the path's motion, w h = 0.05 at the 1 kHz physics step: stable), plus the controller
  // model's gravity; the Scene saturates it to the drives' limits.
  void hold_torque(Eigen::VectorXd& tau) {
    if (inner_.control() == engine::ControlSignal::kVelocityReference) {
      tau.setZero();  // u = 0: the servo stops the joints
      return;
    }
    if (mode_ == EstopMode::kZeroTorque) {
      tau.setZero();
      return;
    }
    constexpr double w = 50.0;
    const Eigen::VectorXd& q = inner_.q();
    const Eigen::VectorXd& qd = inner_.qd();
    const Eigen::VectorXd acc = w * w * (q_hold_ - q) - 2.0 * w * qd;
    tau = hold_model_.mass_matrix(q) * acc + hold_model_.gravity_torque(q);
  }

  std::unique_ptr<engine::RobotInterface> robot_;
  engine::RobotInterface& inner_;
  std::vector<engine::TorquePulse> disturbances_;
  std::function<bool()> estop_;
  EstopMode mode_;
  engine::RigidBodyModel hold_model_;  // its own copy (no state shared with the controller)
  Eigen::VectorXd cmd_, total_, q_hold_;
  bool estopped_ = false, effect_recorded_ = false;
  std::optional<std::string> fault_, supervision_;
  EstopInfo info_;
  double rest_time_ = std::numeric_limits<double>::quiet_NaN();
};

TrackingRunResult error(std::string message) {
  TrackingRunResult r;
  r.status = TrackingRunStatus::kError;
  r.message = std::move(message);
  return r;
}

}  // namespace

bool has_mismatch(const TrackingRunOptions& o) {
  return o.inertia_scale != 1.0 || o.friction_scale != 1.0 || o.payload.mass_kg > 0.0 ||
         o.servo_time_constant_scale != 1.0;
}

engine::RobotDescription true_robot_description(engine::RobotDescription d, const TrackingRunOptions& o) {
  for (engine::JointDescription& j : d.joints) {
    j.link.mass_kg *= o.inertia_scale;
    j.link.inertia_kg_m2 *= o.inertia_scale;
    j.armature_kg_m2 *= o.inertia_scale;
    j.friction.viscous *= o.friction_scale;
    j.friction.coulomb *= o.friction_scale;
  }
  return d;
}

engine::Payload carried_payload(const engine::Payload& known, const engine::Payload& unmodelled) {
  if (!(unmodelled.mass_kg > 0.0)) return known;
  if (!(known.mass_kg > 0.0)) return unmodelled;
  // Two rigid bodies in the tool frame: one body at the common centre of mass (parallel-axis
  // theorem for each part's inertia about it).
  const double m = known.mass_kg + unmodelled.mass_kg;
  const Eigen::Vector3d c = (known.mass_kg * known.com_m + unmodelled.mass_kg * unmodelled.com_m) / m;
  auto shifted = [&c](const engine::Payload& p) {
    const Eigen::Vector3d d = p.com_m - c;
    return Eigen::Matrix3d(p.inertia_kg_m2 +
                           p.mass_kg * (d.squaredNorm() * Eigen::Matrix3d::Identity() - d * d.transpose()));
  };
  engine::Payload sum;
  sum.mass_kg = m;
  sum.com_m = c;
  sum.inertia_kg_m2 = shifted(known) + shifted(unmodelled);
  return sum;
}

engine::Problem true_model_problem(const engine::Problem& problem, const engine::RobotDescription& simulated_robot,
                                   const TrackingRunOptions& o) {
  const auto* rb = dynamic_cast<const engine::RigidBodyModel*>(problem.model.get());
  if (rb == nullptr) throw std::invalid_argument("problem.model: a rigid-body model is needed");
  const engine::Payload payload = carried_payload(rb->payload(), o.payload);
  engine::RigidBodyModelOptions mo;
  mo.armature = engine::ArmatureModel::kLinkInertia;  // as the simulated plant has it
  engine::Problem truth{problem.path,
                        std::make_unique<engine::RigidBodyModel>(true_robot_description(simulated_robot, o),
                                                                 payload, mo),
                        problem.limits, problem.sdot_start, problem.sdot_end};
  if (problem.control == engine::ControlSignal::kVelocityReference && problem.control_model) {
    // The same bound on u for the true servo: its lag (M) times the mismatch scale.
    truth.control = problem.control;
    const auto* c = dynamic_cast<const engine::ConstantModel*>(problem.control_model.get());
    truth.control_model = c != nullptr ? std::make_unique<engine::ConstantModel>(
                                             c->inertia() * o.servo_time_constant_scale, c->viscous())
                                       : problem.control_model->clone();
  }
  return truth;
}

namespace {

// The first difference in the joints' kinematics or mass properties between a plan's robot
// and the tracked one, in words (empty if none beyond 1e-9 relative).
std::string robot_difference(const engine::RobotDescription& plan, const engine::RobotDescription& robot) {
  if (plan.dof() != robot.dof()) return "it has " + std::to_string(plan.dof()) + " joints";
  const auto differs = [](const auto& a, const auto& b) {
    const double scale = 1.0 + std::max(std::abs(a.maxCoeff()), std::abs(b.maxCoeff()));
    return (a - b).cwiseAbs().maxCoeff() > 1e-9 * scale;
  };
  const auto differs1 = [](double a, double b) { return std::abs(a - b) > 1e-9 * (1.0 + std::abs(b)); };
  if (differs(plan.gravity_m_s2, robot.gravity_m_s2)) return "its gravity differs";
  for (int j = 0; j < robot.dof(); ++j) {
    const auto& a = plan.joints[static_cast<std::size_t>(j)];
    const auto& b = robot.joints[static_cast<std::size_t>(j)];
    const std::string joint = "joint " + std::to_string(j + 1);
    if (differs(a.origin.xyz_m, b.origin.xyz_m) || differs(a.origin.rpy_rad, b.origin.rpy_rad)) {
      return joint + "'s origin differs";
    }
    if (differs(a.axis, b.axis)) return joint + "'s axis differs";
    if (differs1(a.link.mass_kg, b.link.mass_kg)) return joint + "'s link mass differs";
    if (differs(a.link.com_m, b.link.com_m)) return joint + "'s link centre of mass differs";
    if (differs(a.link.inertia_kg_m2, b.link.inertia_kg_m2)) return joint + "'s link inertia differs";
    if (differs1(a.armature_kg_m2, b.armature_kg_m2)) return joint + "'s armature differs";
  }
  return {};
}

}  // namespace

std::vector<PlanObjection> plan_objections(const engine::Problem& problem,
                                           const engine::RobotDescription& robot) {
  std::vector<PlanObjection> out;
  const int n = robot.dof();
  if (problem.control == engine::ControlSignal::kVelocityReference &&
      (!problem.control_model || !problem.limits.control_min || !problem.limits.control_max)) {
    out.push_back({"/velocity_reference", "a velocity-reference plan needs the joints' model and the bound on u"});
    return out;
  }
  if (problem.path.dof() != n) {
    out.push_back({"/q", "the path has " + std::to_string(problem.path.dof()) + " joints, the robot " +
                             std::to_string(n)});
    return out;
  }
  const auto num = [](double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", v);
    return std::string(buf);
  };
  if (problem.sdot_start != 0.0) {
    out.push_back({"/boundary/sdot_start", "a tracked plan starts at rest (the robot stands on f(0)), not at " +
                                               num(problem.sdot_start) + " 1/s"});
  }
  if (problem.sdot_end != 0.0) {
    out.push_back({"/boundary/sdot_end", "a tracked plan ends at rest: from " + num(problem.sdot_end) +
                                             " 1/s the robot would run past the path's end"});
  }
  // A rigid-body plan must be for this robot: its torques and the controller's model come from
  // the plan's description (a 6-joint robot 1.5 times the IRB140's size and twice its mass was
  // tracked on the IRB140, outside check #8). Kinematics, masses, inertias and armatures must
  // be the robot's (to 1e-9); the name, the friction, the tool frame and the payload may differ.
  if (const auto* rb = dynamic_cast<const engine::RigidBodyModel*>(problem.model.get())) {
    if (const std::string why = robot_difference(rb->description(), robot); !why.empty()) {
      // Named by what differs, the description, not the name: the two are often both "irb140"
      // (an inline description with other masses read "for robot \"irb140\", not \"irb140\"").
      const std::string& planned = rb->description().name;
      out.push_back({"/model/robot", "this robot's description " +
                                         (planned == robot.name ? std::string()
                                                                : "(\"" + robot.name + "\") ") +
                                         "differs from the one the plan was made for" +
                                         (planned == robot.name ? " (both named \"" + planned + "\")"
                                                                : " (\"" + planned + "\")") +
                                         ": " + why});
    }
  }
  // Beyond the robot's limit by more than rounding.
  const auto over = [](double plan, double limit) { return plan > limit + 1e-9 * std::abs(limit) + 1e-12; };
  const engine::Limits& lim = problem.limits;
  bool robot_velocity = false, robot_acceleration = false;
  for (const auto& joint : robot.joints) {
    robot_velocity |= std::isfinite(joint.limits.velocity);
    robot_acceleration |= joint.limits.acceleration.has_value();
  }
  if (robot_velocity && !lim.velocity) {
    out.push_back({"/limits/velocity", "absent: the plan does not hold the robot's joint velocity limits "
                                       "(leave out `limits` to plan with all of the robot's own)"});
  }
  if (robot_acceleration && !lim.acceleration) {
    out.push_back({"/limits/acceleration", "absent: the plan does not hold the robot's joint acceleration limits"});
  }
  for (int j = 0; j < n; ++j) {
    const engine::JointLimits& jl = robot.joints[static_cast<std::size_t>(j)].limits;
    const std::string joint = "joint " + std::to_string(j + 1) + " (" + robot.joints[static_cast<std::size_t>(j)].name + ")";
    const std::string at = "/" + std::to_string(j);
    if (lim.velocity && over((*lim.velocity)[j] * lim.velocity_scale, jl.velocity)) {
      out.push_back({"/limits/velocity" + at, joint + ": " + num((*lim.velocity)[j] * lim.velocity_scale) +
                                                 " rad/s is more than the robot's " + num(jl.velocity)});
    }
    if (lim.acceleration && jl.acceleration &&
        over((*lim.acceleration)[j] * lim.acceleration_scale, *jl.acceleration)) {
      out.push_back({"/limits/acceleration" + at,
                     joint + ": " + num((*lim.acceleration)[j] * lim.acceleration_scale) +
                         " rad/s^2 is more than the robot's " + num(*jl.acceleration)});
    }
    if (lim.torque_max && over((*lim.torque_max)[j], jl.torque_max)) {
      out.push_back({"/limits/torque_max" + at, joint + ": " + num((*lim.torque_max)[j]) +
                                                    " N m is more than the robot's " + num(jl.torque_max)});
    }
    if (lim.torque_min && over(-(*lim.torque_min)[j], -jl.torque_min)) {
      out.push_back({"/limits/torque_min" + at, joint + ": " + num((*lim.torque_min)[j]) +
                                                    " N m is below the robot's " + num(jl.torque_min)});
    }
    // A velocity reference is a joint speed: the servo clips it to the velocity limit, so a
    // bound beyond it would be a signal the robot does not follow.
    if (lim.control_max && (over((*lim.control_max)[j], jl.velocity) || over(-(*lim.control_min)[j], jl.velocity))) {
      out.push_back({"/velocity_reference/bound_rad_s" + at,
                     joint + ": a velocity-reference bound of " + num((*lim.control_max)[j]) +
                         " rad/s is more than the robot's velocity limit " + num(jl.velocity)});
    }
  }
  // The joint ranges, on a dense sampling and at every knot of the path.
  Eigen::VectorXd lo = Eigen::VectorXd::Constant(n, std::numeric_limits<double>::infinity());
  Eigen::VectorXd hi = -lo;
  engine::PathPoint pt;
  const auto visit = [&](double s) {
    problem.path.evaluate(s, pt, 2);
    lo = lo.cwiseMin(pt.q);
    hi = hi.cwiseMax(pt.q);
  };
  constexpr int kRangePoints = 4001;
  for (int k = 0; k < kRangePoints; ++k) visit(static_cast<double>(k) / (kRangePoints - 1));
  for (double s : problem.path.knots()) visit(s);
  for (int j = 0; j < n; ++j) {
    const engine::JointLimits& jl = robot.joints[static_cast<std::size_t>(j)].limits;
    if (lo[j] < jl.lower - 1e-9 || hi[j] > jl.upper + 1e-9) {
      out.push_back({"/q", "joint " + std::to_string(j + 1) + " (" + robot.joints[static_cast<std::size_t>(j)].name +
                               ") moves over [" + num(lo[j]) + ", " + num(hi[j]) + "] rad, outside its range [" +
                               num(jl.lower) + ", " + num(jl.upper) + "]"});
    }
  }
  return out;
}

TrackingRunResult run_tracking_session(const engine::RobotDescription& true_robot,
                                       const engine::RobotDescription& controller_robot,
                                       const engine::Problem& problem,
                                       const engine::SolveResult& plan,
                                       const TrackingRunOptions& o) {
  const int n = problem.path.dof();
  if (n <= 0) return error("problem.path: empty path");
  if (plan.status != engine::SolveStatus::kOptimal) {
    return error("plan.status: the plan is not optimal (" +
                 std::string(engine::to_string(plan.status)) + "): nothing to track");
  }
  if (plan.profile.s.size() < 2) return error("plan.profile: fewer than 2 nodes");
  if (true_robot.dof() != n) {
    return error("true_robot: " + std::to_string(true_robot.dof()) +
                 " joints, the path has " + std::to_string(n));
  }
  if (controller_robot.dof() != n) {
    // Also the case of a constant-model plan for a robot of another size.
    return error("controller_robot: " + std::to_string(controller_robot.dof()) +
                 " joints, the path has " + std::to_string(n) +
                 (problem.model ? "" : " (the problem has no rigid-body model)"));
  }
  if (const auto objections = plan_objections(problem, true_robot); !objections.empty()) {
    return error("problem" + objections.front().pointer + ": " + objections.front().message);
  }
  if (!(o.period_s > 0.0) || !std::isfinite(o.period_s)) return error("period_s: must be > 0");
  if (o.max_deviation_m && !(*o.max_deviation_m >= 0.0 && std::isfinite(*o.max_deviation_m))) {
    return error("max_deviation_m: must be finite and >= 0 (0 = no path supervision)");
  }
  if (!(o.inertia_scale > 0.0) || !std::isfinite(o.inertia_scale)) {
    return error("inertia_scale: must be finite and > 0");
  }
  if (!(o.friction_scale >= 0.0) || !std::isfinite(o.friction_scale)) {
    return error("friction_scale: must be finite and >= 0");
  }
  const bool velocity_reference = problem.control == engine::ControlSignal::kVelocityReference;
  if (o.robot && (has_mismatch(o) || !o.disturbances.empty() || !o.joint_friction)) {
    return error("robot: model errors, disturbances and friction switches act on the simulated robot; the "
                 "session drives another robot (TrackingRunOptions::robot)");
  }
  if (velocity_reference && !o.disturbances.empty()) {
    return error("disturbances: torque pulses act on the drives of the torque mode; a velocity-reference "
                 "session has the robot's servo computing the torques");
  }
  if (!(o.servo_time_constant_scale > 0.0 && o.servo_time_constant_scale <= 10.0)) {
    return error("servo_time_constant_scale: must be in (0, 10]");
  }
  if (!velocity_reference && o.servo_time_constant_scale != 1.0) {
    return error("servo_time_constant_scale: the robot's servo is bypassed in the torque mode; only a "
                 "velocity-reference plan is tracked through it");
  }
  for (std::size_t k = 0; k < o.disturbances.size(); ++k) {
    const auto& p = o.disturbances[k];
    if (p.torque_N_m.size() != n || !p.torque_N_m.allFinite() || !std::isfinite(p.start_s) ||
        std::isnan(p.duration_s) || p.duration_s < 0.0) {
      return error("disturbances[" + std::to_string(k) + "]: expected a finite start, a "
                   "duration >= 0 and " + std::to_string(n) + " finite torques");
    }
  }

  try {
    true_robot.validate();
    controller_robot.validate();
    o.payload.validate();
    o.controller_payload.validate();
  } catch (const std::exception& e) {
    return error(std::string("robot or payload: ") + e.what());
  }

  TrackingRunResult res;
  try {
    engine::TrackingPlan tplan = engine::make_tracking_plan(problem, plan);
    tplan.true_model_time_s = o.true_model_time_s;
    tplan.samples = o.path_samples;
    // The exact model of the Bullet plant has the armature as link inertia (see
    // TrackingRunOptions::controller_armature); mismatch options act on the truth only.
    engine::RigidBodyModelOptions controller_options;
    controller_options.armature = o.controller_armature;
    const engine::RigidBodyModel controller(controller_robot, o.controller_payload,
                                            controller_options);

    engine::TrackingOptions to;
    to.pvc = o.pvc;
    to.pvc.period_s = o.period_s;
    to.pvc.alpha = o.alpha;
    to.pvc.torque_reserve = o.torque_reserve;
    Eigen::VectorXd tmin(n), tmax(n);
    for (int i = 0; i < n; ++i) {
      tmin[i] = controller_robot.joints[i].limits.torque_min;
      tmax[i] = controller_robot.joints[i].limits.torque_max;
    }
    if (problem.limits.torque_min) tmin = *problem.limits.torque_min;
    if (problem.limits.torque_max) tmax = *problem.limits.torque_max;
    if (velocity_reference) {
      // The PVC's signal is u (paper eq. 14): its bounds (eqs. 15-17) come from |u| <= U.
      tmin = *problem.limits.control_min;
      tmax = *problem.limits.control_max;
    }
    to.pvc.torque_min = tmin;
    to.pvc.torque_max = tmax;
    if (o.use_velocity_limits && problem.limits.velocity) {
      to.pvc.velocity_limit = *problem.limits.velocity * problem.limits.velocity_scale;
    }
    if (o.use_velocity_limits && problem.limits.acceleration) {
      to.pvc.acceleration_limit = *problem.limits.acceleration * problem.limits.acceleration_scale;
    }
    if (o.pvc.joint_kp.size() == 0 && o.pvc.joint_kv.size() == 0 && o.pvc.joint_ki.size() == 0) {
      if (!(o.arm_bandwidth_rad_s > 0.0) || !(o.wrist_bandwidth_rad_s > 0.0)) {
        return error("arm_bandwidth_rad_s / wrist_bandwidth_rad_s: must be > 0");
      }
      to.pvc.joint_kp.resize(n);
      to.pvc.joint_kv.resize(n);
      to.pvc.joint_ki.resize(n);
      const double w_cap = 0.36 / o.period_s;
      for (int i = 0; i < n; ++i) {
        const double w =
            std::min(w_cap, (n == 6 && i >= 3) ? o.wrist_bandwidth_rad_s : o.arm_bandwidth_rad_s);
        to.pvc.joint_kp[i] = 3.0 * w * w;
        to.pvc.joint_kv[i] = 3.0 * w;
        to.pvc.joint_ki[i] = w * w * w;
      }
    }
    to.max_time_s = o.max_time_s;
    to.settle_timeout_s = o.settle_timeout_s;
    to.ring_inner_radius_m = o.ring_inner_radius_m;
    to.bar_radius_m = o.bar_radius_m;
    to.keep_log = o.keep_log;
    to.kinematics = &controller;  // Cartesian figures with the robot's kinematics in both modes
    to.tip_in_tool_m = o.tip_in_tool_m ? *o.tip_in_tool_m : Eigen::Vector3d(make_probe_tool().tcp.translation());
    try {
      to.pvc.validate(n);
    } catch (const std::exception& e) {
      return error(std::string("pvc: ") + e.what());
    }

    SceneOptions so;
    so.robot = true_robot_description(true_robot, o);
    so.initial_q = tplan.path.evaluate(0.0).q;  // at rest on f(0)
    so.joint_friction = o.joint_friction;
    // The robot carries what the controller knows of (the problem's payload) and what it
    // does not (the options' payload).
    const engine::Payload carried = carried_payload(o.controller_payload, o.payload);
    if (carried.mass_kg > 0.0) {
      ToolOptions tool;
      tool.mass = carried;
      so.tool = tool;
    }
    const double ratio = o.period_s / so.step_s;
    so.control_period_steps = static_cast<int>(std::lround(ratio));
    if (so.control_period_steps < 1 ||
        std::abs(ratio - so.control_period_steps) > 1e-9 * ratio) {
      return error("period_s: must be a whole multiple of the 1 ms physics step");
    }
    res.control_period_steps = so.control_period_steps;
    if (velocity_reference) {
      // The robot's servo (docs/velocity-reference.md §1): its time constant T times the
      // mismatch scale, and a model that knows the load the controller knows (an unmodelled
      // payload is unknown to the servo as well).
      so.velocity_servo.time_constant_s *= o.servo_time_constant_scale;
      if (o.payload.mass_kg > 0.0) so.velocity_servo.model_payload = o.controller_payload;
    }

    std::unique_ptr<engine::RobotInterface> embedded;
    engine::RobotInterface* robot = nullptr;
    if (o.robot) {
      // Another robot than the embedded one (an EGM link): at rest on f(0), taking the
      // plan's signal once per control period; it may refuse to move (docs/egm.md §4).
      std::string refusal;
      robot = o.robot(so.initial_q, problem.control, refusal);
      if (!robot) return error("robot: " + (refusal.empty() ? std::string("refused") : refusal));
      if (robot->dof() != n) return error("robot: " + std::to_string(robot->dof()) + " joints, the path has " + std::to_string(n));
      if (robot->control() != problem.control) return error("robot: it does not take the plan's control signal");
      if (std::abs(robot->step_s() - o.period_s) > 1e-9) {
        return error("robot: it takes one signal every " + std::to_string(robot->step_s()) + " s, the period is " +
                     std::to_string(o.period_s) + " s");
      }
    } else {
      embedded = std::make_unique<BulletPlant>(std::move(so), problem.control);
    }
    SessionPlant plant(std::move(embedded), robot, o, controller);

    bool estop_seen = false;
    const double max_deviation =
        o.max_deviation_m.value_or(robot != nullptr ? TrackingRunOptions::kRobotMaxDeviation_m : 0.0);
    const engine::TrackingObserver observer = [&](const engine::TrackingSample& s) {
      bool go_on = true;
      if (o.observer) go_on = o.observer(s);
      if (max_deviation > 0.0 && std::isfinite(s.deviation_m) && s.deviation_m > max_deviation) {
        char buf[160];
        std::snprintf(buf, sizeof buf,
                      "the tool left the path: the tip is %.2f mm from the planned path at t = %.3f s, "
                      "sigma = %.4f (the supervision's bound is %.2f mm)",
                      s.deviation_m * 1e3, s.t_s, s.sigma, max_deviation * 1e3);
        plant.supervision_stop(buf);
      }
      if (plant.estopped()) {
        if (!estop_seen) plant.set_estop_sigma(s.sigma);
        estop_seen = true;
        return false;  // the reference stops too (the drives already ignore it)
      }
      if (plant.stop_reason()) return false;  // the robot's fault (it gets the hold) or the supervision's
      return go_on;
    };

    const auto t0 = std::chrono::steady_clock::now();
    // The controller's model: the robot's rigid-body model (torque mode), or the joints'
    // u = M qdd + D qd of the plan (velocity-reference mode): beta1 = M f', beta2 = M f''
    // sigma_dot^2 + D qd + M (feedback), paper eq. (14) with the PID of pvc.hpp.
    const engine::TorqueModel& pvc_model =
        velocity_reference ? static_cast<const engine::TorqueModel&>(*problem.control_model) : controller;
    res.tracking = engine::run_tracking(tplan, pvc_model, plant, to, observer);
    res.control = problem.control;
    res.servo_saturated_steps = velocity_reference ? plant.servo_saturated_steps() : 0;
    // After an e-stop, keep the simulation running for estop_hold_s in total, to see the
    // robot come to rest under the hold torques, and on until every joint is below 0.01 rad/s
    // (a slow creep under the hold: 0.005-0.02 rad/s after 0.5 s, measured), at most
    // kEstopHoldMax_s: a session ends with the robot at rest.
    if (plant.estopped()) {
      const double until = plant.info().poll_time_s + o.estop_hold_s;
      const double limit = plant.info().poll_time_s + std::max(o.estop_hold_s, kEstopHoldMax_s);
      while (plant.time_s() < until ||
             (plant.qd().cwiseAbs().maxCoeff() >= kRestSpeed_rad_s && plant.time_s() < limit)) {
        plant.step();
      }
    }
    if (robot != nullptr) robot->release();  // an external robot outlives the session
    res.final_q = plant.q();
    res.final_qd = plant.qd();
    res.final_time_s = plant.time_s();
    const auto t1 = std::chrono::steady_clock::now();
    res.wall_time_s = std::chrono::duration<double>(t1 - t0).count();
    res.realtime_factor = res.wall_time_s > 0.0 ? plant.time_s() / res.wall_time_s : 0.0;
    res.estop = plant.info();

    switch (res.tracking.status) {
      case engine::TrackingStatus::kReachedEnd: res.status = TrackingRunStatus::kReachedEnd; break;
      case engine::TrackingStatus::kStopped: res.status = TrackingRunStatus::kStopped; break;
      case engine::TrackingStatus::kTimeout: res.status = TrackingRunStatus::kTimeout; break;
      case engine::TrackingStatus::kDiverged: res.status = TrackingRunStatus::kDiverged; break;
    }
    res.message = res.tracking.message;
    if (plant.stop_reason() && !res.estop.triggered) {
      res.robot_fault = *plant.stop_reason();
      res.status = TrackingRunStatus::kStopped;
      res.message = "robot fault: " + res.robot_fault + "; " + res.message;
    }
    if (res.estop.triggered) {
      res.status = TrackingRunStatus::kEstopped;
      res.message = "e-stop at t = " + std::to_string(res.estop.poll_time_s) + " s";
    }
    const auto* plan_model = dynamic_cast<const engine::RigidBodyModel*>(problem.model.get());
    if (plan_model != nullptr && plan_model->options().armature != o.controller_armature) {
      // Say why a plan may run above its braking curves or short of torque
      // (docs/robot-format.md, "Dynamics conventions"; docs/method.md §6.4).
      res.message += std::string(res.message.empty() ? "" : "; ") + "note: the plan's armature model (" +
                     engine::to_string(plan_model->options().armature) +
                     ") is not the simulated robot's, so the plan is not exact for it";
    }
  } catch (const std::exception& e) {
    return error(e.what());
  }
  return res;
}

}  // namespace optrack::sim
