#pragma once
// The time-optimal path-parameterisation problem and its solution (docs/method.md §2).
#include <Eigen/Core>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "optrack/engine/path.hpp"
#include "optrack/engine/torque_model.hpp"

namespace optrack::engine {

/// Joint limits; an absent entry means "no limit of that kind". Sizes = dof.
struct Limits {
  std::optional<Eigen::VectorXd> velocity;      ///< |qd_i| <= velocity_i          [rad/s]
  std::optional<Eigen::VectorXd> acceleration;  ///< |qdd_i| <= acceleration_i     [rad/s^2]
  std::optional<Eigen::VectorXd> torque_min;    ///< tau_i >= torque_min_i         [N m]
  std::optional<Eigen::VectorXd> torque_max;    ///< tau_i <= torque_max_i         [N m]
  double velocity_scale = 1.0;      ///< MoveIt-style scaling factor in (0, 1]
  double acceleration_scale = 1.0;  ///< MoveIt-style scaling factor in (0, 1]
};

enum class Method { kAuto, kReachability, kCollocation };

struct SolveOptions {
  Method method = Method::kAuto;
  /// Number of grid points (intervals + 1). 0 = the method's default.
  int grid_points = 0;
  /// Paper §6.2 derivative weighting of the control signal (0 = pure time-optimal).
  double derivative_weight = 0.0;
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
};

enum class SolveStatus {
  kOptimal,          ///< converged
  kInfeasible,       ///< no feasible speed profile (e.g. gravity exceeds a torque limit)
  kIterationLimit,
  kTimeLimit,
  kCancelled,
  kNumericalError,
};
const char* to_string(SolveStatus status);
const char* to_string(Method method);

/// Kind of constraint row (see constraints.hpp).
enum class RowKind { kTorque, kVelocity, kAcceleration };

/// The speed profile on the solution grid (state nodes in increasing s).
struct Profile {
  std::vector<double> s;      ///< path coordinate of each node
  std::vector<double> x;      ///< sdot^2 [1/s^2], >= 0
  std::vector<double> u;      ///< sddot [1/s^2] at each node (piecewise data interpolated)
  std::vector<double> t;      ///< time at each node [s], t[0] = 0
  Eigen::MatrixXd tau;        ///< nodes x dof, joint torque [N m] (empty without a model)
  /// Per node: index of the most active constraint row (see PathConstraints), -1 if none
  /// within tolerance. Kind and joint of that row in active_kind / active_joint.
  std::vector<int> active_joint;
  std::vector<int> active_kind;  ///< static_cast<int>(RowKind), -1 if none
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
  Profile profile;
  SolverStats stats;
};

/// Progress callback: fraction in [0, 1], iteration; return false to cancel.
using ProgressFn = std::function<bool(double fraction, int iteration)>;

}  // namespace optrack::engine
