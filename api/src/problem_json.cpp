#include "optrack/api/problem_json.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cstdio>
#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <utility>

#include "json_util.hpp"
#include "optrack/api/robot_json.hpp"
#include "optrack/api/servo_model_json.hpp"
#include "optrack/engine/robot.hpp"

namespace optrack::api {

ValidationError::ValidationError(std::vector<FieldError> errors) : errors_(std::move(errors)) {
  what_ = "invalid input";
  for (const auto& e : errors_) what_ += "; " + e.pointer + ": " + e.message;
}

namespace {

using internal::optional_int;
using internal::optional_matrix;
using internal::optional_number;
using internal::optional_string;
using internal::optional_vector;

// Largest magnitude a limit may have (docs/formats.md §2.3): far beyond any joint (N m, rad/s,
// rad/s²), and far enough below the double range that x = sdot² cannot overflow (limits of
// ±1e308 did, the solve ending as "unbounded"). Up to it a large value works as "no limit on
// this joint".
constexpr double kMaxLimitMagnitude = 1e15;
constexpr double kInf = std::numeric_limits<double>::infinity();

std::optional<Eigen::VectorXd> limit_vector(const nlohmann::json& limits, const char* key, int dof,
                                            bool positive, std::vector<FieldError>& errors) {
  auto v = optional_vector(limits, key, "/limits", errors, 64);
  if (v.empty()) return std::nullopt;
  const std::string ptr = std::string("/limits/") + key;
  if (static_cast<int>(v.size()) != dof) {
    errors.push_back({ptr, "must have one entry per joint (" + std::to_string(dof) + ")"});
    return std::nullopt;
  }
  for (size_t i = 0; i < v.size(); ++i) {
    if (positive && !(v[i] > 0)) {
      errors.push_back({ptr + "/" + std::to_string(i), "must be > 0"});
      return std::nullopt;
    }
    if (!(std::abs(v[i]) <= kMaxLimitMagnitude)) {
      errors.push_back({ptr + "/" + std::to_string(i),
                        "must be at most 1e15 in magnitude (no joint comes near it; give a large "
                        "value up to 1e15, or leave the whole limit out, for no limit)"});
      return std::nullopt;
    }
  }
  return Eigen::Map<Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
}

// A per-joint value given as one number for every joint or as an array of dof numbers, each
// > 0 and at most kMaxLimitMagnitude; nullopt (with an error) otherwise, nullopt without one
// when absent.
std::optional<Eigen::VectorXd> joint_values(const nlohmann::json& obj, const char* key,
                                            const std::string& base, int dof,
                                            std::vector<FieldError>& errors) {
  const auto it = obj.find(key);
  if (it == obj.end() || it->is_null()) return std::nullopt;
  const std::string ptr = base + "/" + key;
  std::vector<double> v;
  if (it->is_number()) {
    v.assign(static_cast<std::size_t>(dof), it->get<double>());
  } else if (it->is_array()) {
    v = optional_vector(obj, key, base, errors, 64);
    if (v.empty()) {
      if (it->empty()) errors.push_back({ptr, "must be a number or one entry per joint (" + std::to_string(dof) + ")"});
      return std::nullopt;
    }
    if (static_cast<int>(v.size()) != dof) {
      errors.push_back({ptr, "must be a number or one entry per joint (" + std::to_string(dof) + ")"});
      return std::nullopt;
    }
  } else {
    errors.push_back({ptr, "must be a number or an array of numbers"});
    return std::nullopt;
  }
  for (std::size_t i = 0; i < v.size(); ++i) {
    const std::string at = it->is_array() ? ptr + "/" + std::to_string(i) : ptr;
    if (!(v[i] > 0.0) || !(v[i] <= kMaxLimitMagnitude)) {
      errors.push_back({at, "must be > 0 and at most 1e15"});
      return std::nullopt;
    }
  }
  return Eigen::Map<Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
}

// "control" and "velocity_reference" (docs/formats.md §2.8): the control signal, the joints'
// model u = M qdd + D qd and the bound |u_i| <= bound_i. The model is the paper's constant one
// per joint (eq. 3), as a diagonal ConstantModel: the same constant-model rows optrack solves
// for torque problems, with u in place of tau.
void parse_control(const nlohmann::json& j, int dof, ProblemRequest& out,
                   std::vector<FieldError>& errors) {
  const std::string control =
      optional_string(j, "control", "", errors).value_or(engine::to_string(engine::ControlSignal::kTorque));
  const auto vr = j.find("velocity_reference");
  const bool has_vr = vr != j.end() && !vr->is_null();
  const std::string base = "/velocity_reference";
  if (control == engine::to_string(engine::ControlSignal::kTorque)) {
    if (has_vr) errors.push_back({base, "only with \"control\": \"velocity_reference\""});
    return;
  }
  if (control != engine::to_string(engine::ControlSignal::kVelocityReference)) {
    errors.push_back({"/control", "must be \"torque\" or \"velocity_reference\""});
    return;
  }
  out.problem.control = engine::ControlSignal::kVelocityReference;
  if (!has_vr || !vr->is_object()) {
    errors.push_back({base, "required with \"control\": \"velocity_reference\": an object with the "
                            "joints' model (time_constant_s, M_s and D, or servo_model) and bound_rad_s"});
    return;
  }
  if (dof <= 0) return;
  const nlohmann::json& o = *vr;
  internal::check_known_members(o, {"time_constant_s", "M_s", "D", "servo_model", "bound_rad_s"}, base, errors);
  const auto given = [&o](const char* k) { return o.contains(k) && !o[k].is_null(); };
  const int sources = (given("time_constant_s") ? 1 : 0) + (given("M_s") ? 1 : 0) + (given("servo_model") ? 1 : 0);
  Eigen::VectorXd m, d = Eigen::VectorXd::Ones(dof);
  if (sources != 1) {
    errors.push_back({base, "give exactly one model: time_constant_s (M = T, D = 1 on every joint), "
                            "M_s (with D, default 1) or servo_model (an optrack-velocity-servo-model/1 file)"});
  } else if (given("time_constant_s")) {
    if (auto t = optional_number(o, "time_constant_s", base, errors)) {
      if (!(*t > 0.0 && *t <= 10.0)) {
        errors.push_back({base + "/time_constant_s", "must be in (0, 10] s"});
      } else {
        m = Eigen::VectorXd::Constant(dof, *t);
      }
    }
  } else if (given("M_s")) {
    if (auto v = joint_values(o, "M_s", base, dof, errors)) m = *v;
    if (auto v = joint_values(o, "D", base, dof, errors)) d = *v;
  } else {
    try {
      const ServoModelFile file = parse_servo_model_json(o["servo_model"]);
      if (static_cast<int>(file.joints.size()) != dof) {
        errors.push_back({base + "/servo_model/joints", "has " + std::to_string(file.joints.size()) +
                                                            " joints, the path has " + std::to_string(dof)});
      } else {
        m.resize(dof);
        for (int i = 0; i < dof; ++i) {
          m[i] = file.joints[static_cast<std::size_t>(i)].M_s;
          d[i] = file.joints[static_cast<std::size_t>(i)].D;
        }
      }
    } catch (const ValidationError& e) {
      for (const auto& fe : e.errors()) errors.push_back({base + "/servo_model" + fe.pointer, fe.message});
    }
  }
  if (given("D") && !given("M_s")) errors.push_back({base + "/D", "only with M_s"});
  const auto bound = joint_values(o, "bound_rad_s", base, dof, errors);
  if (!given("bound_rad_s")) {
    errors.push_back({base + "/bound_rad_s", "required: |u_i| <= bound [rad/s], one number or one per joint"});
  }
  if (m.size() != dof || !bound) return;
  try {
    out.problem.control_model = std::make_unique<engine::ConstantModel>(
        Eigen::MatrixXd(m.asDiagonal()), Eigen::MatrixXd(d.asDiagonal()));
  } catch (const std::invalid_argument& e) {
    errors.push_back({base, e.what()});
    return;
  }
  out.problem.limits.control_min = -*bound;
  out.problem.limits.control_max = *bound;
}

// Viscous friction dissipates: qd' D qd >= 0 for every joint velocity qd, i.e. the symmetric
// part (D + D')/2 is positive semidefinite, and in particular no diagonal entry is negative
// (docs/formats.md §2.2). A negative one (outside check oc14: [[-5]]) is a motor that pushes
// harder the faster it goes; it was accepted and planned for.
void check_viscous(const Eigen::MatrixXd& d, std::vector<FieldError>& errors) {
  for (Eigen::Index i = 0; i < d.rows(); ++i) {
    if (d(i, i) < 0.0) {
      errors.push_back({"/model/viscous/" + std::to_string(i) + "/" + std::to_string(i),
                        "must be >= 0: a viscous friction coefficient is never negative (friction takes energy "
                        "out of the motion, it does not add it)"});
      return;
    }
  }
  if (d.rows() < 2) return;
  const Eigen::MatrixXd sym = 0.5 * (d + d.transpose());
  const double smallest = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(sym, Eigen::EigenvaluesOnly).eigenvalues()(0);
  // Rounding: a PSD matrix's computed eigenvalues may be a few ulps of its size below 0.
  if (smallest < -1e-12 * sym.cwiseAbs().maxCoeff()) {
    char msg[300];
    std::snprintf(msg, sizeof msg,
                  "must be positive semidefinite (qd' D qd >= 0 for every qd: friction never adds energy); "
                  "the smallest eigenvalue of (D + D')/2 is %.6g",
                  smallest);
    errors.push_back({"/model/viscous", msg});
  }
}

engine::Method parse_method(const std::string& m, std::vector<FieldError>& errors) {
  if (m == "auto") return engine::Method::kAuto;
  if (m == "reachability") return engine::Method::kReachability;
  if (m == "collocation") return engine::Method::kCollocation;
  errors.push_back({"/options/method", "must be auto, reachability or collocation"});
  return engine::Method::kAuto;
}

nlohmann::json matrix_rows(const Eigen::MatrixXd& m) {
  nlohmann::json out = nlohmann::json::array();
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    nlohmann::json row = nlohmann::json::array();
    for (Eigen::Index c = 0; c < m.cols(); ++c) row.push_back(m(r, c));
    out.push_back(std::move(row));
  }
  return out;
}

// Inverse of matrix_rows (rows of equal length; empty for an empty array).
Eigen::MatrixXd matrix_from_rows(const nlohmann::json& rows) {
  Eigen::MatrixXd m;
  if (rows.empty()) return m;
  m.resize(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(rows[0].size()));
  for (size_t i = 0; i < rows.size(); ++i) {
    for (size_t c = 0; c < rows[i].size(); ++c) {
      m(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(c)) = rows[i][c].get<double>();
    }
  }
  return m;
}

constexpr engine::SolveStatus kStatuses[] = {
    engine::SolveStatus::kOptimal,   engine::SolveStatus::kInfeasible,
    engine::SolveStatus::kIterationLimit, engine::SolveStatus::kTimeLimit,
    engine::SolveStatus::kCancelled, engine::SolveStatus::kNumericalError,
    engine::SolveStatus::kUnsupported};
constexpr engine::Method kMethods[] = {engine::Method::kAuto, engine::Method::kReachability,
                                       engine::Method::kCollocation};
constexpr engine::RowKind kRowKinds[] = {engine::RowKind::kTorque, engine::RowKind::kVelocity,
                                         engine::RowKind::kAcceleration, engine::RowKind::kControl};

// The one reverse lookup of an engine wire name (engine::to_string gives the names).
template <typename E, std::size_t N>
std::optional<E> from_name(const E (&values)[N], const std::string& name) {
  for (E v : values) {
    if (name == engine::to_string(v)) return v;
  }
  return std::nullopt;
}

nlohmann::json binding_json(const std::optional<engine::BindingRow>& row) {
  if (!row) return nullptr;
  return {{"kind", engine::to_string(row->kind)}, {"joint", row->joint}};
}

std::optional<engine::BindingRow> binding_from_json(const nlohmann::json& j) {
  if (!j.is_object()) return std::nullopt;
  const auto kind = from_name(kRowKinds, j.value("kind", std::string()));
  if (!kind) return std::nullopt;
  return engine::BindingRow{*kind, j.value("joint", 0)};
}

// The result's own check (docs/formats.md §6.2, max_limit_excess).
nlohmann::json limit_excess_json(const engine::LimitExcess& e) {
  nlohmann::json j{{"relative", e.relative}, {"s", e.s},        {"t", e.t},
                   {"at_nodes", e.at_nodes}, {"points", e.points}};
  j["kind"] = e.row ? nlohmann::json(engine::to_string(e.row->kind)) : nlohmann::json(nullptr);
  j["joint"] = e.row ? nlohmann::json(e.row->joint) : nlohmann::json(nullptr);
  return j;
}

engine::LimitExcess limit_excess_from_json(const nlohmann::json& j) {
  engine::LimitExcess e;
  e.relative = j.value("relative", e.relative);
  e.s = j.value("s", 0.0);
  e.t = j.value("t", 0.0);
  e.at_nodes = j.value("at_nodes", e.at_nodes);
  e.points = j.value("points", 0);
  if (j.contains("kind") && j["kind"].is_string()) e.row = binding_from_json(j);
  return e;
}

}  // namespace

ProblemRequest parse_problem(const nlohmann::json& j, const PathSamples* samples) {
  if (!j.is_object()) throw ValidationError(std::vector<FieldError>{{"/", "must be a JSON object"}});
  std::vector<FieldError> errors;
  ProblemRequest out;
  if (samples) {
    out.name = optional_string(j, "name", "", errors).value_or("unnamed");
    out.samples = *samples;
    // A stored path that does not move (stored before such paths were refused, docs/formats.md §4).
    if (auto e = path_motion_error(samples->q, "/path_id")) errors.push_back(std::move(*e));
  } else {
    // The path is the problem's own object: its name is the problem's, read (and checked,
    // its errors reported once) by parse_path_json.
    try {
      out.samples = parse_path_json(j, "");
      out.name = out.samples.name;
    } catch (const ValidationError& e) {
      errors.insert(errors.end(), e.errors().begin(), e.errors().end());
    }
  }

  // --- model ---
  const auto model_it = j.find("model");
  const auto limits_it = j.find("limits");
  // Limit vectors given; a limits object with only the scales means the robot's own limits,
  // scaled (e.g. {"velocity_scale": 0.3}: MoveIt-style "30 % speed").
  const bool has_limits = limits_it != j.end() && limits_it->is_object() && [&] {
                            for (const char* k : {"velocity", "acceleration", "torque_min", "torque_max"}) {
                              if (limits_it->contains(k) && !(*limits_it)[k].is_null()) return true;
                            }
                            return false;
                          }();
  nlohmann::json model = model_it != j.end() ? *model_it : nlohmann::json();
  if (!model.is_null() && !model.is_object()) {
    errors.push_back({"/model", "must be an object or null"});
    model = nlohmann::json();
  }
  const bool has_inertia = model.is_object() && model.contains("inertia") && !model["inertia"].is_null();
  const bool has_robot = model.is_object() && model.contains("robot") && !model["robot"].is_null();
  if (model.is_object()) {
    // Strict (docs/api.md, "Strict objects"): the model is what the plan, and then the robot,
    // moves by. A member of the other kind of model was dropped without a word ("payload"
    // with no robot planned for the default robot without it).
    internal::check_known_members(model, {"inertia", "viscous", "robot", "payload", "armature"}, "/model", errors);
    const auto given = [&model](const char* k) { return model.contains(k) && !model[k].is_null(); };
    for (const char* k : {"payload", "armature"}) {
      if (given(k) && !has_robot) errors.push_back({std::string("/model/") + k, "only with model.robot (a rigid-body model)"});
    }
    if (given("viscous") && !has_inertia) {
      errors.push_back({"/model/viscous", "only with model.inertia (the constant model)"});
    }
  }
  if (!has_inertia && !has_robot && !has_limits) {
    // An identified path with nothing else: the built-in robot with its own limits.
    model = nlohmann::json{{"robot", "irb140"}};
  }
  std::optional<engine::RobotDescription> robot;
  if (has_inertia && model.contains("robot") && !model["robot"].is_null()) {
    errors.push_back({"/model", "give either inertia/viscous (constant model) or robot, not both"});
  } else if (model.is_object() && model.contains("robot") && !model["robot"].is_null()) {
    try {
      robot = resolve_robot_json(model["robot"], "/model/robot");
      engine::Payload payload;
      if (model.contains("payload") && !model["payload"].is_null()) {
        payload = parse_payload_json(model["payload"], "/model/payload");
      }
      // Default: the armature as link inertia, which is how the simulated robot (Bullet, the
      // robot optrack tracks on) has it, so that a plan is exact for it; "reflected_rotor" is
      // the physical model of a real geared drive (docs/robot-format.md, "Dynamics
      // conventions"; docs/formats.md §2.2).
      engine::RigidBodyModelOptions mo;
      mo.armature = engine::ArmatureModel::kLinkInertia;
      if (model.contains("armature") && !model["armature"].is_null()) {
        const auto& a = model["armature"];
        if (a == engine::to_string(engine::ArmatureModel::kReflectedRotor)) {
          mo.armature = engine::ArmatureModel::kReflectedRotor;
        } else if (a == engine::to_string(engine::ArmatureModel::kLinkInertia)) {
          mo.armature = engine::ArmatureModel::kLinkInertia;
        } else {
          errors.push_back({"/model/armature", "must be \"reflected_rotor\" or \"link_inertia\""});
        }
      }
      out.problem.model = std::make_unique<engine::RigidBodyModel>(*robot, payload, mo);
      out.model_kind = "rigid_body";
      out.robot_name = robot->name;
    } catch (const ValidationError& e) {
      errors.insert(errors.end(), e.errors().begin(), e.errors().end());
    } catch (const std::invalid_argument& e) {
      errors.push_back({"/model", e.what()});
    }
  } else if (has_inertia) {
    const Eigen::MatrixXd m = optional_matrix(model, "inertia", "/model", errors, 64, 64);
    const Eigen::MatrixXd d = optional_matrix(model, "viscous", "/model", errors, 64, 64);
    if (errors.empty() && d.size() > 0 && d.rows() == d.cols()) check_viscous(d, errors);
    if (errors.empty()) {
      try {
        out.problem.model = std::make_unique<engine::ConstantModel>(m, d);
        out.model_kind = "constant";
      } catch (const std::invalid_argument& e) {
        const std::string msg = e.what();
        errors.push_back({msg.rfind("viscous", 0) == 0 ? "/model/viscous" : "/model/inertia", msg});
      }
    }
  } else {
    out.model_kind = "none";
  }
  const int dof = out.samples.dof();
  if (out.problem.model && dof > 0 && out.problem.model->dof() != dof) {
    errors.push_back({"/model", "has " + std::to_string(out.problem.model->dof()) +
                                    " joints but the path has " + std::to_string(dof)});
  }

  // --- limits ---
  auto& lim = out.problem.limits;
  bool torque_refused = false;  // a torque vector with its own error: not "go together" too
  if (limits_it != j.end() && limits_it->is_object()) {
    // Strict (docs/api.md, "Strict objects"): "velocity_scal": 0.3 planned at full speed.
    internal::check_known_members(*limits_it, {"velocity", "acceleration", "torque_min", "torque_max",
                                               "velocity_scale", "acceleration_scale"},
                                  "/limits", errors);
  }
  if (limits_it != j.end() && !limits_it->is_null() && !limits_it->is_object()) {
    errors.push_back({"/limits", "must be an object"});
  } else if (has_limits && dof > 0) {
    lim.velocity = limit_vector(*limits_it, "velocity", dof, true, errors);
    lim.acceleration = limit_vector(*limits_it, "acceleration", dof, true, errors);
    const std::size_t before = errors.size();
    lim.torque_min = limit_vector(*limits_it, "torque_min", dof, false, errors);
    lim.torque_max = limit_vector(*limits_it, "torque_max", dof, false, errors);
    torque_refused = errors.size() != before;
  } else if (robot && robot->dof() == dof) {
    // The robot's own limits, joint by joint: a kind of limit that some joint has is imposed
    // on every joint that has it, and a joint without it gets kMaxLimitMagnitude (no limit on
    // that joint, and a number the problem as solved can write). All or nothing instead, one
    // joint without an acceleration limit dropped every joint's (outside check D18).
    Eigen::VectorXd v(dof), tmin(dof), tmax(dof), acc(dof);
    bool any_v = false, any_torque = false, any_acc = false;
    const auto own = [](double limit, bool& any) {
      if (std::isfinite(limit)) any = true;
      return std::clamp(limit, -kMaxLimitMagnitude, kMaxLimitMagnitude);
    };
    for (int i = 0; i < dof; ++i) {
      const auto& l = robot->joints[static_cast<size_t>(i)].limits;
      v[i] = own(l.velocity, any_v);
      tmin[i] = own(l.torque_min, any_torque);
      tmax[i] = own(l.torque_max, any_torque);
      acc[i] = own(l.acceleration.value_or(kInf), any_acc);
    }
    if (any_v) lim.velocity = v;
    if (any_torque) {
      lim.torque_min = tmin;
      lim.torque_max = tmax;
    }
    if (any_acc) lim.acceleration = acc;
  }
  if (limits_it != j.end() && limits_it->is_object()) {
    if (auto v = optional_number(*limits_it, "velocity_scale", "/limits", errors)) {
      if (!(*v > 0 && *v <= 1)) errors.push_back({"/limits/velocity_scale", "must be in (0, 1]"});
      lim.velocity_scale = *v;
    }
    if (auto v = optional_number(*limits_it, "acceleration_scale", "/limits", errors)) {
      if (!(*v > 0 && *v <= 1)) errors.push_back({"/limits/acceleration_scale", "must be in (0, 1]"});
      lim.acceleration_scale = *v;
    }
  }
  if (torque_refused) {
    // Said already, entry by entry.
  } else if (lim.torque_min.has_value() != lim.torque_max.has_value()) {
    errors.push_back({lim.torque_min ? "/limits/torque_max" : "/limits/torque_min",
                      "torque_min and torque_max go together"});
  } else if (lim.torque_min && lim.torque_max) {
    for (int i = 0; i < dof; ++i) {
      if ((*lim.torque_min)[i] > (*lim.torque_max)[i]) {
        errors.push_back({"/limits/torque_min/" + std::to_string(i), "is greater than torque_max"});
      }
    }
    if (!out.problem.model) errors.push_back({"/model", "torque limits need a model"});
  }
  parse_control(j, dof, out, errors);
  if (errors.empty() && !lim.velocity && !lim.acceleration && !lim.torque_max && !lim.control_max) {
    errors.push_back({"/limits", "no limits at all: the time-optimal motion would be instantaneous"});
  }

  // --- boundary ---
  if (auto b = j.find("boundary"); b != j.end() && !b->is_null()) {
    if (!b->is_object()) {
      errors.push_back({"/boundary", "must be an object"});
    } else {
      internal::check_known_members(*b, {"sdot_start", "sdot_end"}, "/boundary", errors);
      out.problem.sdot_start = optional_number(*b, "sdot_start", "/boundary", errors).value_or(0.0);
      out.problem.sdot_end = optional_number(*b, "sdot_end", "/boundary", errors).value_or(0.0);
      // The methods work on x = sdot^2 (docs/method.md §1.2): a speed whose square is not a finite
      // double (above 1.34e154) cannot be a boundary of either (outside check oc13: sdot_end
      // 1e300 was accepted and the collocation job failed 500 solver_error).
      for (const auto& [value, key] : {std::pair{out.problem.sdot_start, "/boundary/sdot_start"},
                                       std::pair{out.problem.sdot_end, "/boundary/sdot_end"}}) {
        if (value < 0) {
          errors.push_back({key, "must be >= 0"});
        } else if (!std::isfinite(value * value)) {
          errors.push_back({key, "must be at most 1.34e154: its square (the speed variable x = sdot^2) must be finite"});
        }
      }
    }
  }

  // --- options ---
  if (auto o = j.find("options"); o != j.end() && !o->is_null()) {
    if (!o->is_object()) {
      errors.push_back({"/options", "must be an object"});
    } else {
      internal::check_known_members(*o, {"method", "grid_points", "derivative_weight", "derivative_form",
                                         "sample_period_s", "max_iterations", "max_cpu_time_s", "tolerance",
                                         "path_smoothing"},
                                    "/options", errors);
      if (auto m = optional_string(*o, "method", "/options", errors)) out.options.method = parse_method(*m, errors);
      if (auto g = optional_int(*o, "grid_points", "/options", errors, 10, 100000)) out.options.grid_points = *g;
      if (auto w = optional_number(*o, "derivative_weight", "/options", errors)) {
        if (*w < 0) errors.push_back({"/options/derivative_weight", "must be >= 0"});
        out.options.derivative_weight = *w;
      }
      if (auto f = optional_string(*o, "derivative_form", "/options", errors)) {
        if (*f == engine::to_string(engine::DerivativeWeighting::kPathAcceleration)) {
          out.options.derivative_form = engine::DerivativeWeighting::kPathAcceleration;
        } else if (*f == engine::to_string(engine::DerivativeWeighting::kControlRate)) {
          out.options.derivative_form = engine::DerivativeWeighting::kControlRate;
        } else {
          errors.push_back({"/options/derivative_form", "must be \"path_acceleration\" or \"control_rate\""});
        }
      }
      if (auto dt = optional_number(*o, "sample_period_s", "/options", errors)) {
        if (!(*dt > 0 && *dt <= 1)) errors.push_back({"/options/sample_period_s", "must be in (0, 1]"});
        out.sample_period_s = *dt;
      }
      if (auto it = optional_int(*o, "max_iterations", "/options", errors, 1, 100000)) out.options.max_iterations = *it;
      if (auto t = optional_number(*o, "max_cpu_time_s", "/options", errors)) {
        if (!(*t > 0)) errors.push_back({"/options/max_cpu_time_s", "must be > 0"});
        out.options.max_cpu_time_s = *t;
      }
      if (auto t = optional_number(*o, "tolerance", "/options", errors)) {
        if (!(*t > 0 && *t < 1)) errors.push_back({"/options/tolerance", "must be in (0, 1)"});
        out.options.tolerance = *t;
      }
      if (auto sm = optional_number(*o, "path_smoothing", "/options", errors)) {
        if (*sm < 0) errors.push_back({"/options/path_smoothing", "must be >= 0"});
        out.path_smoothing = *sm;
      }
    }
  }
  if (out.options.method == engine::Method::kReachability && out.options.derivative_weight > 0) {
    errors.push_back({"/options/method", "reachability cannot weight control derivatives; use collocation or auto"});
  }
  if (errors.empty() && out.options.derivative_form == engine::DerivativeWeighting::kControlRate &&
      out.problem.control == engine::ControlSignal::kTorque && !lim.torque_max) {
    errors.push_back({"/options/derivative_form",
                      "control_rate weights the torques' rate: the problem needs torque limits (and a "
                      "model), or \"control\": \"velocity_reference\""});
  }
  if (!errors.empty()) throw ValidationError(std::move(errors));

  try {
    out.problem.path = engine::JointPath::fit(out.samples.abscissa(), out.samples.q,
                                              engine::PathFitOptions{out.path_smoothing});
  } catch (const std::invalid_argument& e) {
    throw ValidationError(std::vector<FieldError>{{"/q", e.what()}});
  }
  return out;
}

nlohmann::json summary_json(const engine::SolveResult& r, double solve_time_s) {
  nlohmann::json j{{"status", engine::to_string(r.status)},
                   {"method", engine::to_string(r.method)},
                   // null unless optimal (docs/formats.md §6.2): a failed solve serves no
                   // profile, even one that it computed and then refused (its own limit check)
                   {"traverse_time_s", r.status != engine::SolveStatus::kOptimal || r.profile.s.empty()
                                           ? nlohmann::json(nullptr)
                                           : nlohmann::json(r.traverse_time_s)},
                   {"solve_time_s", solve_time_s},
                   {"grid_points", r.stats.grid_points},
                   {"iterations", r.stats.iterations}};
  if (r.pure_time_s) {
    j["pure_time_s"] = *r.pure_time_s;
    j["pure_time_method"] = engine::to_string(r.pure_time_method);
  }
  if (r.limit_check) j["max_limit_excess"] = limit_excess_json(*r.limit_check);
  if (!r.profile.s.empty()) j["profile_nodes"] = r.profile.s.size();
  if (!r.message.empty()) j["message"] = r.message;
  if (!r.stats.detail.empty()) j["solver_detail"] = r.stats.detail;
  return j;
}

nlohmann::json profile_json(const engine::SolveResult& r) {
  const auto& p = r.profile;
  std::vector<double> sdot(p.x.size());
  for (size_t i = 0; i < p.x.size(); ++i) sdot[i] = std::sqrt(std::max(0.0, p.x[i]));
  nlohmann::json j{{"s", p.s}, {"x", p.x}, {"sdot", sdot}, {"sddot", p.u}, {"t", p.t},
                   {"representation", p.linear_x ? "linear_x" : "linear_sddot"}};
  if (p.tau.size() > 0) j["tau"] = matrix_rows(p.tau);
  if (p.control.size() > 0) j["control"] = matrix_rows(p.control);
  nlohmann::json active = nlohmann::json::array();
  for (const auto& a : p.active) active.push_back(binding_json(a));
  j["active"] = std::move(active);
  return j;
}

nlohmann::json pure_profile_json(const engine::Profile& p) {
  // A copy for comparison and plotting, not for tracking: every k-th node (and the last), at
  // most kPureProfileNodes, so that a weighted result grows by ~30 kB, not by its full size.
  const std::size_t n = p.s.size();
  const std::size_t step = n <= kPureProfileNodes ? 1 : (n + kPureProfileNodes - 2) / (kPureProfileNodes - 1);
  std::vector<double> s, sdot, sddot;
  for (std::size_t i = 0; i < n; i += step) {
    s.push_back(p.s[i]);
    sdot.push_back(std::sqrt(std::max(0.0, p.x[i])));
    sddot.push_back(p.u[i]);
  }
  if (n > 0 && (n - 1) % step != 0) {
    s.push_back(p.s[n - 1]);
    sdot.push_back(std::sqrt(std::max(0.0, p.x[n - 1])));
    sddot.push_back(p.u[n - 1]);
  }
  return {{"s", s}, {"sdot", sdot}, {"sddot", sddot}};
}

std::string profile_csv(const engine::SolveResult& r) {
  const auto& p = r.profile;
  const auto dof = p.tau.cols();
  const auto controls = p.control.cols();
  std::string out = "s,x,sdot,sddot,t";
  for (Eigen::Index c = 0; c < dof; ++c) out += ",tau" + std::to_string(c + 1);
  for (Eigen::Index c = 0; c < controls; ++c) out += ",u" + std::to_string(c + 1);
  out += ",active_kind,active_joint\n";
  char buf[160];
  for (size_t i = 0; i < p.s.size(); ++i) {
    std::snprintf(buf, sizeof buf, "%.17g,%.17g,%.17g,%.17g,%.17g", p.s[i], p.x[i],
                  std::sqrt(std::max(0.0, p.x[i])), p.u[i], p.t[i]);
    out += buf;
    for (Eigen::Index c = 0; c < dof; ++c) {
      std::snprintf(buf, sizeof buf, ",%.17g", p.tau(static_cast<Eigen::Index>(i), c));
      out += buf;
    }
    for (Eigen::Index c = 0; c < controls; ++c) {
      std::snprintf(buf, sizeof buf, ",%.17g", p.control(static_cast<Eigen::Index>(i), c));
      out += buf;
    }
    const auto& a = i < p.active.size() ? p.active[i] : std::nullopt;
    out += std::string(",") + (a ? engine::to_string(a->kind) : "none") + "," +
           (a ? std::to_string(a->joint + 1) : std::string()) + "\n";
  }
  return out;
}

nlohmann::json trajectory_json(const engine::Trajectory& tr, double dt) {
  nlohmann::json j{{"dt", dt}, {"t", tr.t}, {"q", matrix_rows(tr.q)}, {"qd", matrix_rows(tr.qd)},
                   {"qdd", matrix_rows(tr.qdd)}};
  if (tr.tau.size() > 0) j["tau"] = matrix_rows(tr.tau);
  return j;
}

namespace {

std::string trajectory_csv_header(const engine::Trajectory& tr) {
  const auto n = tr.q.cols();
  std::string out = "t";
  for (const char* group : {"q", "qd", "qdd", "tau"}) {
    if (std::string(group) == "tau" && tr.tau.size() == 0) continue;
    for (Eigen::Index c = 0; c < n; ++c) out += std::string(",") + group + std::to_string(c + 1);
  }
  out += "\n";
  return out;
}

void append_trajectory_csv_rows(const engine::Trajectory& tr, size_t from, size_t to, std::string& out) {
  const auto n = tr.q.cols();
  char buf[32];
  for (size_t i = from; i < to; ++i) {
    const auto r = static_cast<Eigen::Index>(i);
    std::snprintf(buf, sizeof buf, "%.15g", tr.t[i]);
    out += buf;
    for (const Eigen::MatrixXd* m : {&tr.q, &tr.qd, &tr.qdd, &tr.tau}) {
      if (m->size() == 0) continue;
      for (Eigen::Index c = 0; c < n; ++c) {
        std::snprintf(buf, sizeof buf, ",%.12g", (*m)(r, c));
        out += buf;
      }
    }
    out += "\n";
  }
}

}  // namespace

TrajectoryStream::TrajectoryStream(engine::Trajectory trajectory, double dt, Format format,
                                   std::size_t rows_per_piece)
    : tr_(std::move(trajectory)), dt_(dt), format_(format), rows_(std::max<std::size_t>(1, rows_per_piece)) {}

std::string TrajectoryStream::next() {
  if (finished_) return {};
  if (format_ == Format::kJson) return json_piece();
  std::string out;
  if (section_ < 0) {
    out = trajectory_csv_header(tr_);
    section_ = 0;
  }
  const size_t to = std::min(tr_.t.size(), next_row_ + rows_);
  append_trajectory_csv_rows(tr_, next_row_, to, out);
  next_row_ = to;
  if (next_row_ >= tr_.t.size()) finished_ = true;
  return out;
}

// The keys in nlohmann's (sorted) order, each value dumped by nlohmann itself, so that the
// bytes are those of trajectory_json(...).dump(): {"dt":..,"q":[..],"qd":[..],"qdd":[..],
// "t":[..],"tau":[..]}.
std::string TrajectoryStream::json_piece() {
  static constexpr const char* kKeys[] = {"q", "qd", "qdd", "t", "tau"};
  const Eigen::MatrixXd* matrices[] = {&tr_.q, &tr_.qd, &tr_.qdd, nullptr, &tr_.tau};
  std::string out;
  if (section_ < 0) {
    out = "{\"dt\":" + nlohmann::json(dt_).dump();
    section_ = 0;
    next_row_ = 0;
  }
  while (section_ < 5) {
    const bool is_t = section_ == 3;
    const Eigen::MatrixXd* m = matrices[section_];
    if (section_ == 4 && tr_.tau.size() == 0) {
      ++section_;
      continue;
    }
    const size_t count = is_t ? tr_.t.size() : static_cast<size_t>(m->rows());
    if (next_row_ == 0) out += std::string(",\"") + kKeys[section_] + "\":[";
    const size_t to = std::min(count, next_row_ + rows_);
    for (size_t i = next_row_; i < to; ++i) {
      if (i > 0) out += ',';
      if (is_t) {
        out += nlohmann::json(tr_.t[i]).dump();
      } else {
        nlohmann::json row = nlohmann::json::array();
        for (Eigen::Index c = 0; c < m->cols(); ++c) row.push_back((*m)(static_cast<Eigen::Index>(i), c));
        out += row.dump();
      }
    }
    next_row_ = to;
    if (next_row_ < count) return out;  // the rest of this array in the next piece
    out += ']';
    ++section_;
    next_row_ = 0;
    if (out.size() > 64 * rows_) return out;
  }
  out += '}';
  finished_ = true;
  return out;
}

std::string trajectory_csv(const engine::Trajectory& tr) {
  std::string out = trajectory_csv_header(tr);
  append_trajectory_csv_rows(tr, 0, tr.t.size(), out);
  return out;
}

nlohmann::json solved_problem_json(nlohmann::json request, const ProblemRequest& parsed) {
  nlohmann::json problem = std::move(request);
  // The problem as solved: samples always inline, defaults made explicit.
  const auto samples = path_to_json(parsed.samples);
  for (const char* k : {"q", "s", "t"}) {
    problem.erase(k);
    if (samples.contains(k)) problem[k] = samples[k];
  }
  problem.erase("path_id");
  // A rigid-body model given by default ("model" absent, null or {}) names its robot, so
  // that the problem as solved parses to the same model again (optrack track --plan).
  if (parsed.model_kind == "rigid_body") {
    auto& model = problem["model"];
    if (!model.is_object()) model = nlohmann::json::object();
    if (!model.contains("robot") || model["robot"].is_null()) model["robot"] = parsed.robot_name;
  }
  if (const auto* rb = dynamic_cast<const engine::RigidBodyModel*>(parsed.problem.model.get())) {
    problem["model"]["armature"] = engine::to_string(rb->options().armature);
  }
  const auto& lim = parsed.problem.limits;
  auto vec = [](const std::optional<Eigen::VectorXd>& v) {
    return v ? nlohmann::json(std::vector<double>(v->data(), v->data() + v->size())) : nlohmann::json(nullptr);
  };
  problem["control"] = engine::to_string(parsed.problem.control);
  problem["limits"] = {{"velocity", vec(lim.velocity)}, {"acceleration", vec(lim.acceleration)},
                       {"torque_min", vec(lim.torque_min)}, {"torque_max", vec(lim.torque_max)},
                       {"velocity_scale", lim.velocity_scale},
                       {"acceleration_scale", lim.acceleration_scale}};
  return problem;
}

nlohmann::json full_result_json(const nlohmann::json& request, const ProblemRequest& parsed,
                                const engine::SolveResult& result, double solve_time_s) {
  nlohmann::json solution = summary_json(result, solve_time_s);
  solution["profile"] = profile_json(result);
  if (result.pure_profile) solution["pure_profile"] = pure_profile_json(*result.pure_profile);
  return {{"problem", solved_problem_json(request, parsed)}, {"solution", solution}};
}

engine::SolveResult solution_from_json(const nlohmann::json& s, const engine::Profile* profile) {
  engine::SolveResult r;
  r.status = from_name(kStatuses, s.at("status").get<std::string>())
                 .value_or(engine::SolveStatus::kNumericalError);
  r.method = from_name(kMethods, s.at("method").get<std::string>()).value_or(engine::Method::kAuto);
  const auto& time = s.at("traverse_time_s");
  r.traverse_time_s = time.is_null() ? 0.0 : time.get<double>();
  if (s.contains("pure_time_s")) {
    r.pure_time_s = s["pure_time_s"].get<double>();
    r.pure_time_method = from_name(kMethods, s.value("pure_time_method", std::string()))
                             .value_or(engine::Method::kAuto);
  }
  if (s.contains("max_limit_excess")) r.limit_check = limit_excess_from_json(s["max_limit_excess"]);
  r.message = s.value("message", "");
  r.stats.grid_points = s.value("grid_points", 0);
  r.stats.iterations = s.value("iterations", 0);
  r.stats.detail = s.value("solver_detail", "");
  if (s.contains("pure_profile") && s["pure_profile"].is_object()) {
    const auto& pp = s["pure_profile"];
    engine::Profile pure;
    pure.s = pp.at("s").get<std::vector<double>>();
    for (double v : pp.at("sdot").get<std::vector<double>>()) pure.x.push_back(v * v);
    pure.u = pp.at("sddot").get<std::vector<double>>();
    r.pure_profile = std::move(pure);
  }
  if (profile) {
    r.profile = *profile;
    return r;
  }
  const auto& p = s.at("profile");
  r.profile.s = p.at("s").get<std::vector<double>>();
  r.profile.x = p.at("x").get<std::vector<double>>();
  r.profile.u = p.at("sddot").get<std::vector<double>>();
  r.profile.t = p.at("t").get<std::vector<double>>();
  // Results stored before the representation was named have x linear between the nodes
  // (docs/formats.md §6.3).
  r.profile.linear_x = p.value("representation", std::string("linear_x")) == "linear_x";
  if (p.contains("active") && p["active"].is_array()) {
    for (const auto& a : p["active"]) r.profile.active.push_back(binding_from_json(a));
  }
  if (p.contains("tau")) r.profile.tau = matrix_from_rows(p["tau"]);
  if (p.contains("control")) r.profile.control = matrix_from_rows(p["control"]);
  return r;
}

}  // namespace optrack::api
