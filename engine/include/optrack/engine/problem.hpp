#pragma once
// The time-optimal path-parameterisation problem and its solution (docs/method.md §2).
#include <Eigen/Core>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "optrack/engine/control_signal.hpp"
#include "optrack/engine/path.hpp"
#include "optrack/engine/torque_model.hpp"

namespace optrack::engine {

/// Joint limits; an absent entry means "no limit of that kind". Sizes = dof.
struct Limits {
  std::optional<Eigen::VectorXd> velocity;      ///< |qd_i| <= velocity_i          [rad/s]
  std::optional<Eigen::VectorXd> acceleration;  ///< |qdd_i| <= acceleration_i     [rad/s^2]
  std::optional<Eigen::VectorXd> torque_min;    ///< tau_i >= torque_min_i         [N m]
  std::optional<Eigen::VectorXd> torque_max;    ///< tau_i <= torque_max_i         [N m]
  /// Bounds on the control signal u_i = (control model)(q, qd, qdd)_i of a velocity-reference
  /// problem (Problem::control_model; docs/formats.md §2.8) [rad/s]. Given together.
  std::optional<Eigen::VectorXd> control_min;
  std::optional<Eigen::VectorXd> control_max;
  double velocity_scale = 1.0;      ///< MoveIt-style scaling factor in (0, 1]
  double acceleration_scale = 1.0;  ///< MoveIt-style scaling factor in (0, 1]
};

enum class Method { kAuto, kReachability, kCollocation };

// ControlSignal (what the robot is commanded with): control_signal.hpp.

/// What the derivative weighting (paper §6.2, eq. 9) penalises (docs/method.md §2.5).
enum class DerivativeWeighting {
  /// rho sum_k (sddot_{k+1} - sddot_k)^2 / ds_k: the path acceleration's change per unit path
  /// length (the form optrack had first; it needs no model).
  kPathAcceleration,
  /// rho sum_k sum_i (c_{k+1,i} - c_{k,i})^2 / dt_k: the control signal's own change per unit
  /// time, c = the joint torques (ControlSignal::kTorque) or the velocity references
  /// (kVelocityReference), dt_k the time between the points on the pure time-optimal profile.
  kControlRate,
};
/// Wire name: "path_acceleration", "control_rate".
const char* to_string(DerivativeWeighting form);

struct SolveOptions {
  Method method = Method::kAuto;
  /// Number of grid points (intervals + 1). 0 = the method's default.
  int grid_points = 0;
  /// Paper §6.2 derivative weighting of the control signal (0 = pure time-optimal).
  double derivative_weight = 0.0;
  /// What derivative_weight multiplies.
  DerivativeWeighting derivative_form = DerivativeWeighting::kPathAcceleration;
  int max_iterations = 3000;
  double max_cpu_time_s = 120.0;
  double tolerance = 1e-9;
};

struct Problem {
  JointPath path;
  std::unique_ptr<TorqueModel> model;  ///< may be null when there are no torque limits
  Limits limits;
  double sdot_start = 0.0;  ///< [1/s]
  double sdot_end = 0.0;    ///< [1/s]
  /// The control signal. kVelocityReference needs control_model; `model` is then the robot's
  /// torque model, whose torque limits (if any) still bound the plan.
  ControlSignal control = ControlSignal::kTorque;
  /// Velocity reference only: u = control_model->inverse_dynamics(q, qd, qdd) [rad/s], e.g.
  /// ConstantModel(diag(M_i), diag(D_i)) with M_i in seconds and D_i dimensionless.
  std::unique_ptr<TorqueModel> control_model = nullptr;
};

enum class SolveStatus {
  kOptimal,          ///< converged
  kInfeasible,       ///< no feasible speed profile (e.g. gravity exceeds a torque limit)
  kIterationLimit,
  kTimeLimit,
  kCancelled,
  kNumericalError,
  kUnsupported,      ///< the method cannot take this problem (SolveResult::message says why)
};
const char* to_string(SolveStatus status);
const char* to_string(Method method);

/// Kind of constraint row (see constraints.hpp).
enum class RowKind { kTorque, kVelocity, kAcceleration, kControl };
/// Wire name of a row kind: "torque", "velocity", "acceleration", "control" (a bound on the
/// velocity reference u).
const char* to_string(RowKind kind);

/// A limit row of one joint: the row that binds at a node, or the one with the largest excess.
struct BindingRow {
  RowKind kind = RowKind::kTorque;
  int joint = 0;  ///< 0-based
};

/// The speed profile on the solution grid (nodes in increasing s), in the representation that
/// is served (docs/method.md §1.2): s̈ = u is linear in s between nodes, so x = ṡ² is quadratic,
/// x_{i+1} = x_i + h_i (u_i + u_{i+1}); speed_profile.hpp evaluates it.
struct Profile {
  std::vector<double> s;      ///< path coordinate of each node
  std::vector<double> x;      ///< sdot^2 [1/s^2], >= 0
  std::vector<double> u;      ///< sddot [1/s^2] at each node
  std::vector<double> t;      ///< time at each node [s], t[0] = 0
  Eigen::MatrixXd tau;        ///< nodes x dof, joint torque [N m] (empty without a model)
  /// nodes x dof, the velocity reference u [rad/s] of a velocity-reference problem (else empty)
  Eigen::MatrixXd control;
  /// Per node: the most active limit row, if one is within the solver's tolerance of its limit.
  std::vector<std::optional<BindingRow>> active;
  /// Profiles stored before the representation above (docs/formats.md §6.3): x linear between
  /// nodes, u the interval's constant. Read back for old results only.
  bool linear_x = false;
};

/// The largest limit excess of a profile, found by re-evaluating it densely (limit_check.hpp):
/// relative to the limit, <= 0 when every limit holds.
struct LimitExcess {
  double relative = -std::numeric_limits<double>::infinity();  ///< worst (value - limit) / |limit|
  std::optional<BindingRow> row;  ///< the limit of the worst point (none without limits)
  double s = 0.0;                 ///< where: path coordinate
  double t = 0.0;                 ///< and time [s]
  double at_nodes = -std::numeric_limits<double>::infinity();  ///< worst excess at the nodes alone
  int points = 0;                 ///< points evaluated
};

struct SolverStats {
  int iterations = 0;
  int grid_points = 0;
  double objective = 0.0;
  std::string detail;  ///< solver-specific status text (e.g. Ipopt's return code)
};

struct SolveResult {
  SolveStatus status = SolveStatus::kNumericalError;
  std::string message;            ///< human-readable reason when not optimal
  Method method = Method::kAuto;  ///< the method that produced the profile
  double traverse_time_s = 0.0;   ///< recomputed exactly from the profile
  std::optional<double> pure_time_s;  ///< pure time-optimal time when weighting is on
  Method pure_time_method = Method::kAuto;  ///< the method that computed pure_time_s
  Profile profile;
  /// With derivative weighting only: the pure time-optimal profile whose time is pure_time_s
  /// (s, x, u; no torques), kept so that the two can be compared (docs/formats.md §6.1).
  std::optional<Profile> pure_profile;
  /// The profile's own check (optimal results): the dense re-evaluation of limit_check.hpp.
  std::optional<LimitExcess> limit_check;
  SolverStats stats;
  /// Set with kUnsupported when the method could not take a point where the path stops
  /// (f' = 0 for every joint at once): where (method auto then solves by collocation).
  std::optional<double> path_stop_s;
};

/// Progress callback: fraction in [0, 1], iteration; return false to cancel.
using ProgressFn = std::function<bool(double fraction, int iteration)>;

}  // namespace optrack::engine
