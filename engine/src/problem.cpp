#include "optrack/engine/problem.hpp"

namespace optrack::engine {

// The one place where solver outcomes get their wire names.
const char* to_string(SolveStatus status) {
  switch (status) {
    case SolveStatus::kOptimal: return "optimal";
    case SolveStatus::kInfeasible: return "infeasible";
    case SolveStatus::kIterationLimit: return "iteration_limit";
    case SolveStatus::kTimeLimit: return "time_limit";
    case SolveStatus::kCancelled: return "cancelled";
    case SolveStatus::kNumericalError: return "numerical_error";
    case SolveStatus::kUnsupported: return "unsupported";
  }
  return "numerical_error";
}

const char* to_string(RowKind kind) {
  switch (kind) {
    case RowKind::kTorque: return "torque";
    case RowKind::kVelocity: return "velocity";
    case RowKind::kAcceleration: return "acceleration";
    case RowKind::kControl: return "control";
  }
  return "torque";
}

const char* to_string(ControlSignal signal) {
  switch (signal) {
    case ControlSignal::kTorque: return "torque";
    case ControlSignal::kVelocityReference: return "velocity_reference";
  }
  return "torque";
}

const char* to_string(DerivativeWeighting form) {
  switch (form) {
    case DerivativeWeighting::kPathAcceleration: return "path_acceleration";
    case DerivativeWeighting::kControlRate: return "control_rate";
  }
  return "path_acceleration";
}

const char* to_string(Method method) {
  switch (method) {
    case Method::kAuto: return "auto";
    case Method::kReachability: return "reachability";
    case Method::kCollocation: return "collocation";
  }
  return "auto";
}

}  // namespace optrack::engine
