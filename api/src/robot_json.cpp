#include "optrack/api/robot_json.hpp"

#include <cmath>
#include <initializer_list>
#include <limits>
#include <numbers>
#include <optional>
#include <set>
#include <stdexcept>
#include <utility>

#include "json_util.hpp"

namespace optrack::api {

namespace internal {
// Generated at configure time from models/*.json (api/CMakeLists.txt, cmake/embed.cmake).
const std::vector<std::pair<std::string, std::string>>& embedded_robot_models();
}  // namespace internal

namespace {

using nlohmann::json;
using Errors = std::vector<FieldError>;

// RFC 6901: '~' -> "~0", '/' -> "~1" in a pointer token.
std::string escape_token(const std::string& key) {
  std::string out;
  for (const char ch : key) {
    if (ch == '~') {
      out += "~0";
    } else if (ch == '/') {
      out += "~1";
    } else {
      out += ch;
    }
  }
  return out;
}

// Unknown fields are errors: a typo such as "mass" for "mass_kg" or "lower_deg" for
// "lower_rad" must not silently fall back to a default.
void check_keys(const json& obj, std::initializer_list<const char*> allowed,
                const std::string& base, Errors& errors) {
  for (const auto& [key, value] : obj.items()) {
    bool known = false;
    for (const char* a : allowed) known = known || key == a;
    if (!known) errors.push_back({base + "/" + escape_token(key), "unknown field"});
  }
}

// Absent or null -> nullopt; otherwise an object (error recorded if not).
const json* optional_object(const json& obj, const char* key, const std::string& base,
                            Errors& errors) {
  const auto it = obj.find(key);
  if (it == obj.end() || it->is_null()) return nullptr;
  if (!it->is_object()) {
    errors.push_back({base + "/" + key, "must be an object"});
    return nullptr;
  }
  return &*it;
}

std::optional<Eigen::Vector3d> optional_vec3(const json& obj, const char* key,
                                             const std::string& base, Errors& errors) {
  const auto it = obj.find(key);
  if (it == obj.end() || it->is_null()) return std::nullopt;
  const std::string ptr = base + "/" + key;
  if (!it->is_array() || it->size() != 3) {
    errors.push_back({ptr, "must be an array of 3 numbers"});
    return std::nullopt;
  }
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) {
    const json& e = (*it)[static_cast<std::size_t>(i)];
    if (!internal::finite_number(e)) {
      errors.push_back({ptr + "/" + std::to_string(i), "must be a finite number"});
      return std::nullopt;
    }
    v[i] = e.get<double>();
  }
  return v;
}

// A number with a lower bound; `strict` = bound excluded.
std::optional<double> bounded_number(const json& obj, const char* key, const std::string& base,
                                     Errors& errors, double bound, bool strict) {
  const std::optional<double> v = internal::optional_number(obj, key, base, errors);
  if (v && (strict ? !(*v > bound) : !(*v >= bound))) {
    errors.push_back({base + "/" + key, std::string("must be ") + (strict ? "> " : ">= ") +
                                            (bound == 0.0 ? "0" : std::to_string(bound))});
    return std::nullopt;
  }
  return v;
}

std::optional<double> required_number(const json& obj, const char* key, const std::string& base,
                                      Errors& errors, double bound, bool strict) {
  const auto it = obj.find(key);
  if (it == obj.end() || it->is_null()) {
    errors.push_back({base + "/" + key, "is required"});
    return std::nullopt;
  }
  return bounded_number(obj, key, base, errors, bound, strict);
}

// Either [[3 x 3]] or {"ixx", "iyy", "izz" (required), "ixy", "ixz", "iyz" (default 0)}.
std::optional<Eigen::Matrix3d> optional_inertia(const json& obj, const char* key,
                                                const std::string& base, Errors& errors) {
  const auto it = obj.find(key);
  if (it == obj.end() || it->is_null()) return std::nullopt;
  const std::string ptr = base + "/" + key;
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
  const std::size_t before = errors.size();
  if (it->is_array()) {
    if (it->size() != 3) {
      errors.push_back({ptr, "must be a 3 x 3 array or an object {ixx, ixy, ...}"});
      return std::nullopt;
    }
    for (std::size_t r = 0; r < 3 && errors.size() == before; ++r) {
      const json& row = (*it)[r];
      const std::string rptr = ptr + "/" + std::to_string(r);
      if (!row.is_array() || row.size() != 3) {
        errors.push_back({rptr, "must be an array of 3 numbers"});
        break;
      }
      for (std::size_t c = 0; c < 3; ++c) {
        if (!internal::finite_number(row[c])) {
          errors.push_back({rptr + "/" + std::to_string(c), "must be a finite number"});
          break;
        }
        m(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = row[c].get<double>();
      }
    }
  } else if (it->is_object()) {
    check_keys(*it, {"ixx", "ixy", "ixz", "iyy", "iyz", "izz"}, ptr, errors);
    const auto entry = [&](const char* k, bool required) {
      if (required && (!it->contains(k) || (*it)[k].is_null())) {
        errors.push_back({ptr + "/" + k, "is required"});
        return 0.0;
      }
      return internal::optional_number(*it, k, ptr, errors).value_or(0.0);
    };
    m(0, 0) = entry("ixx", true);
    m(1, 1) = entry("iyy", true);
    m(2, 2) = entry("izz", true);
    m(0, 1) = m(1, 0) = entry("ixy", false);
    m(0, 2) = m(2, 0) = entry("ixz", false);
    m(1, 2) = m(2, 1) = entry("iyz", false);
  } else {
    errors.push_back({ptr, "must be a 3 x 3 array or an object {ixx, ixy, ...}"});
    return std::nullopt;
  }
  if (errors.size() != before) return std::nullopt;
  if (const std::string problem = engine::inertia_tensor_problem(m); !problem.empty()) {
    errors.push_back({ptr, problem});
    return std::nullopt;
  }
  return m;
}

std::string required_name(const json& obj, const std::string& base, Errors& errors) {
  const auto it = obj.find("name");
  if (it == obj.end() || it->is_null()) {
    errors.push_back({base + "/name", "is required"});
    return "";
  }
  if (!it->is_string() || it->get<std::string>().empty()) {
    errors.push_back({base + "/name", "must be a non-empty string"});
    return "";
  }
  return it->get<std::string>();
}

engine::Origin parse_origin(const json& obj, const std::string& base, Errors& errors) {
  engine::Origin o;
  if (auto v = optional_vec3(obj, "origin_xyz_m", base, errors)) o.xyz_m = *v;
  if (auto v = optional_vec3(obj, "origin_rpy_rad", base, errors)) o.rpy_rad = *v;
  return o;
}

void parse_limits(const json& obj, const std::string& base, engine::JointLimits& l,
                  Errors& errors) {
  check_keys(obj,
             {"lower_rad", "upper_rad", "velocity_rad_s", "torque_N_m", "torque_min_N_m",
              "torque_max_N_m", "acceleration_rad_s2"},
             base, errors);
  const auto lower = internal::optional_number(obj, "lower_rad", base, errors);
  const auto upper = internal::optional_number(obj, "upper_rad", base, errors);
  if (lower) l.lower = *lower;
  if (upper) l.upper = *upper;
  if (lower && upper && *lower > *upper) {
    errors.push_back({base + "/upper_rad", "must be >= lower_rad"});
  }
  if (auto v = bounded_number(obj, "velocity_rad_s", base, errors, 0.0, true)) l.velocity = *v;
  if (auto v = bounded_number(obj, "acceleration_rad_s2", base, errors, 0.0, true)) {
    l.acceleration = *v;
  }
  const auto symmetric = bounded_number(obj, "torque_N_m", base, errors, 0.0, true);
  const auto tmin = internal::optional_number(obj, "torque_min_N_m", base, errors);
  const auto tmax = internal::optional_number(obj, "torque_max_N_m", base, errors);
  if (symmetric && (tmin || tmax)) {
    errors.push_back({base + "/torque_N_m",
                      "give either torque_N_m (symmetric) or torque_min_N_m/torque_max_N_m"});
  } else if (symmetric) {
    l.torque_min = -*symmetric;
    l.torque_max = *symmetric;
  }
  if (tmin) l.torque_min = *tmin;
  if (tmax) l.torque_max = *tmax;
  if (tmin && tmax && *tmin > *tmax) {
    errors.push_back({base + "/torque_max_N_m", "must be >= torque_min_N_m"});
  }
}

engine::JointDescription parse_joint(const json& jj, const std::string& base, Errors& errors) {
  engine::JointDescription d;
  check_keys(jj,
             {"name", "description", "origin_xyz_m", "origin_rpy_rad", "axis", "limits", "friction",
              "armature_kg_m2", "link"},
             base, errors);
  d.name = required_name(jj, base, errors);
  internal::optional_string(jj, "description", base, errors);
  d.origin = parse_origin(jj, base, errors);
  if (!jj.contains("axis") || jj["axis"].is_null()) {
    errors.push_back({base + "/axis", "is required"});
  } else if (auto axis = optional_vec3(jj, "axis", base, errors)) {
    // URDF normalises the axis; so do we, and reject only a (numerically) zero vector.
    // stableNorm: components near 1e300 must not overflow to inf.
    if (!(axis->stableNorm() > 1e-9)) {
      errors.push_back({base + "/axis", "must be a non-zero vector"});
    } else if (std::abs(axis->stableNorm() - 1.0) <= 8 * std::numeric_limits<double>::epsilon()) {
      // Already a unit vector (robot_to_json's output): kept as it is, since normalising it
      // again can change its last bits and the round trip must be exact (robot_json.hpp).
      d.axis = *axis;
    } else {
      d.axis = axis->stableNormalized();
    }
  }
  if (const json* limits = optional_object(jj, "limits", base, errors)) {
    parse_limits(*limits, base + "/limits", d.limits, errors);
  }
  if (const json* friction = optional_object(jj, "friction", base, errors)) {
    const std::string fp = base + "/friction";
    check_keys(*friction, {"viscous_N_m_s_rad", "coulomb_N_m"}, fp, errors);
    d.friction.viscous =
        bounded_number(*friction, "viscous_N_m_s_rad", fp, errors, 0.0, false).value_or(0.0);
    d.friction.coulomb =
        bounded_number(*friction, "coulomb_N_m", fp, errors, 0.0, false).value_or(0.0);
  }
  d.armature_kg_m2 = bounded_number(jj, "armature_kg_m2", base, errors, 0.0, false).value_or(0.0);
  const std::string lp = base + "/link";
  if (!jj.contains("link") || jj["link"].is_null()) {
    errors.push_back({lp, "is required (the mass properties of the link this joint moves)"});
  } else if (const json* link = optional_object(jj, "link", base, errors)) {
    check_keys(*link, {"mass_kg", "com_m", "inertia_kg_m2"}, lp, errors);
    d.link.mass_kg = required_number(*link, "mass_kg", lp, errors, 0.0, false).value_or(0.0);
    if (auto c = optional_vec3(*link, "com_m", lp, errors)) d.link.com_m = *c;
    if (auto i = optional_inertia(*link, "inertia_kg_m2", lp, errors)) d.link.inertia_kg_m2 = *i;
  }
  return d;
}

json vec_json(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

json matrix_json(const Eigen::Matrix3d& m) {
  json rows = json::array();
  for (int r = 0; r < 3; ++r) rows.push_back(json::array({m(r, 0), m(r, 1), m(r, 2)}));
  return rows;
}

// --- built-in robots ---------------------------------------------------------------------

const json& need(const json& j, const char* key, const std::string& where) {
  const auto it = j.find(key);
  if (it == j.end() || it->is_null()) {
    // The embedded data file is part of the build: a missing group is a defect, not input.
    throw std::logic_error("models/irb140.json: missing " + where + "/" + key);
  }
  return *it;
}

Eigen::Vector3d need_vec3(const json& j, const char* key, const std::string& where) {
  const json& a = need(j, key, where);
  if (!a.is_array() || a.size() != 3) {
    throw std::logic_error("models/irb140.json: " + where + "/" + key + " is not a 3-vector");
  }
  return {a[0].get<double>(), a[1].get<double>(), a[2].get<double>()};
}

std::vector<double> need_vector(const json& j, const char* key, const std::string& where,
                                std::size_t n) {
  const json& a = need(j, key, where);
  if (!a.is_array() || a.size() != n) {
    throw std::logic_error("models/irb140.json: " + where + "/" + key + " must have " +
                           std::to_string(n) + " entries");
  }
  return a.get<std::vector<double>>();
}

// The file's convention: "value" holds a measured/datasheet figure; when it is null, the
// group's "placeholder" is the figure to use (its "confidence" says so).
std::vector<double> value_or_placeholder(const json& group, const char* value_key,
                                         const char* placeholder_key, const std::string& where,
                                         std::size_t n) {
  const auto it = group.find(value_key);
  if (it != group.end() && !it->is_null()) return need_vector(group, value_key, where, n);
  return need_vector(group, placeholder_key, where, n);
}

engine::RobotDescription irb140_from_model_file(const std::string& text) {
  const json file = json::parse(text);
  constexpr double kDeg = std::numbers::pi / 180.0;
  engine::RobotDescription r;
  r.name = "irb140";
  // The file gives no gravity; 9.81 is what its derived_checks were computed with.
  r.gravity_m_s2 = Eigen::Vector3d(0.0, 0.0, -9.81);

  const json& chain = need(need(file, "kinematics", ""), "joint_chain_cad_frames", "/kinematics");
  const json& joints = need(chain, "joints", "/kinematics/joint_chain_cad_frames");
  const std::size_t n = joints.size();
  const json& limits = need(file, "limits", "");
  const json& position = need(limits, "position_deg", "/limits");
  const std::vector<double> lower = need_vector(position, "lower", "/limits/position_deg", n);
  const std::vector<double> upper = need_vector(position, "upper", "/limits/position_deg", n);
  // The non-T IRB140 (the robot of the file and of the paper); IRB140T differs on axes 1-2.
  const std::vector<double> velocity =
      need_vector(need(limits, "velocity_deg_s", "/limits"), "IRB140", "/limits/velocity_deg_s", n);
  const json& dynamics = need(file, "dynamics", "");
  const json& links = need(dynamics, "links", "/dynamics");
  const std::vector<double> torque =
      value_or_placeholder(need(dynamics, "joint_torque_limits_N_m", "/dynamics"), "value",
                           "placeholder", "/dynamics/joint_torque_limits_N_m", n);
  const std::vector<double> armature = value_or_placeholder(
      need(dynamics, "armature_reflected_motor_inertia_kg_m2", "/dynamics"), "value", "placeholder",
      "/dynamics/armature_reflected_motor_inertia_kg_m2", n);
  const json& friction = need(dynamics, "friction", "/dynamics");
  const std::vector<double> fc =
      value_or_placeholder(friction, "Fc_N_m", "placeholder_Fc_N_m", "/dynamics/friction", n);
  const std::vector<double> fv = value_or_placeholder(
      friction, "Fv_N_m_s_rad", "placeholder_Fv_N_m_s_rad", "/dynamics/friction", n);
  for (std::size_t i = 0; i < n; ++i) {
    const json& jj = joints[i];
    const std::string where = "/kinematics/joint_chain_cad_frames/joints/" + std::to_string(i);
    engine::JointDescription d;
    d.name = need(jj, "name", where).get<std::string>();
    d.origin.xyz_m = need_vec3(jj, "origin_xyz", where);
    if (jj.contains("origin_rpy")) d.origin.rpy_rad = need_vec3(jj, "origin_rpy", where);
    d.axis = need_vec3(jj, "axis", where);
    d.limits.lower = lower[i] * kDeg;
    d.limits.upper = upper[i] * kDeg;
    d.limits.velocity = velocity[i] * kDeg;
    d.limits.torque_min = -torque[i];
    d.limits.torque_max = torque[i];
    // limits.acceleration is null in the file; its placeholder is a generic guess the file
    // itself advises against ("limit via torque limits instead"), so no acceleration limit.
    d.friction.viscous = fv[i];
    d.friction.coulomb = fc[i];
    d.armature_kg_m2 = armature[i];
    // joint_k moves link_k (the chain's links are named link_1 .. link_n from the base).
    const std::string link_name = "link_" + std::to_string(i + 1);
    const json& link = need(links, link_name.c_str(), "/dynamics/links");
    const std::string lw = "/dynamics/links/" + link_name;
    d.link.mass_kg = need(link, "mass", lw).get<double>();
    d.link.com_m = need_vec3(link, "com", lw);
    const json& in = need(link, "inertia", lw);
    const auto e = [&](const char* k) { return need(in, k, lw + "/inertia").get<double>(); };
    d.link.inertia_kg_m2 << e("ixx"), e("ixy"), e("ixz"), e("ixy"), e("iyy"), e("iyz"), e("ixz"),
        e("iyz"), e("izz");
    r.joints.push_back(std::move(d));
  }
  // Tool frame = ABB/ROS-Industrial "tool0": at the flange centre (link_6 origin), rotated
  // by rpy (0, +90 deg, 0) from link_6 so that z points out of the flange (the file's
  // kinematics.joint_chain_rosi.flange). Payload com_m is given in this frame, like ABB
  // loaddata.
  r.tool.rpy_rad = Eigen::Vector3d(0.0, std::numbers::pi / 2.0, 0.0);
  r.validate();
  return r;
}

const std::string* embedded_model(std::string_view file_name) {
  for (const auto& [name, text] : internal::embedded_robot_models()) {
    if (name == file_name) return &text;
  }
  return nullptr;
}

}  // namespace

engine::RobotDescription parse_robot_json(const json& j, const std::string& base) {
  Errors errors;
  const std::string root = base.empty() ? "/" : base;
  if (!j.is_object()) throw ValidationError(Errors{{root, "must be an object"}});
  engine::RobotDescription r;
  check_keys(j, {"name", "description", "gravity_m_s2", "joints", "tool"}, base, errors);
  r.name = required_name(j, base, errors);
  internal::optional_string(j, "description", base, errors);
  if (auto g = optional_vec3(j, "gravity_m_s2", base, errors)) r.gravity_m_s2 = *g;
  const auto joints = j.find("joints");
  if (joints == j.end() || !joints->is_array() || joints->empty()) {
    errors.push_back({base + "/joints", "must be a non-empty array of joints"});
  } else if (static_cast<int>(joints->size()) > engine::RobotDescription::kMaxJoints) {
    errors.push_back(
        {base + "/joints",
         "at most " + std::to_string(engine::RobotDescription::kMaxJoints) + " joints"});
  } else {
    std::set<std::string> names;
    for (std::size_t i = 0; i < joints->size(); ++i) {
      const std::string jp = base + "/joints/" + std::to_string(i);
      const json& jj = (*joints)[i];
      if (!jj.is_object()) {
        errors.push_back({jp, "must be an object"});
        continue;
      }
      engine::JointDescription d = parse_joint(jj, jp, errors);
      if (!d.name.empty() && !names.insert(d.name).second) {
        errors.push_back({jp + "/name", "duplicate joint name '" + d.name + "'"});
      }
      r.joints.push_back(std::move(d));
    }
  }
  if (const json* tool = optional_object(j, "tool", base, errors)) {
    check_keys(*tool, {"origin_xyz_m", "origin_rpy_rad"}, base + "/tool", errors);
    r.tool = parse_origin(*tool, base + "/tool", errors);
  }
  if (!errors.empty()) throw ValidationError(std::move(errors));
  // Every rule of validate() was checked above with a pointer; this only guards the two
  // lists against drifting apart (a failure here is a defect, reported as such).
  r.validate();
  return r;
}

json robot_to_json(const engine::RobotDescription& robot) {
  json joints = json::array();
  for (const engine::JointDescription& d : robot.joints) {
    json limits = json::object();
    const engine::JointLimits& l = d.limits;
    if (std::isfinite(l.lower)) limits["lower_rad"] = l.lower;
    if (std::isfinite(l.upper)) limits["upper_rad"] = l.upper;
    if (std::isfinite(l.velocity)) limits["velocity_rad_s"] = l.velocity;
    if (std::isfinite(l.torque_min)) limits["torque_min_N_m"] = l.torque_min;
    if (std::isfinite(l.torque_max)) limits["torque_max_N_m"] = l.torque_max;
    if (l.acceleration) limits["acceleration_rad_s2"] = *l.acceleration;
    joints.push_back({
        {"name", d.name},
        {"origin_xyz_m", vec_json(d.origin.xyz_m)},
        {"origin_rpy_rad", vec_json(d.origin.rpy_rad)},
        {"axis", vec_json(d.axis)},
        {"limits", limits},
        {"friction",
         {{"viscous_N_m_s_rad", d.friction.viscous}, {"coulomb_N_m", d.friction.coulomb}}},
        {"armature_kg_m2", d.armature_kg_m2},
        {"link",
         {{"mass_kg", d.link.mass_kg},
          {"com_m", vec_json(d.link.com_m)},
          {"inertia_kg_m2", matrix_json(d.link.inertia_kg_m2)}}},
    });
  }
  return {
      {"name", robot.name},
      {"gravity_m_s2", vec_json(robot.gravity_m_s2)},
      {"joints", joints},
      {"tool",
       {{"origin_xyz_m", vec_json(robot.tool.xyz_m)},
        {"origin_rpy_rad", vec_json(robot.tool.rpy_rad)}}},
  };
}

engine::Payload parse_payload_json(const json& j, const std::string& base) {
  Errors errors;
  if (!j.is_object()) {
    throw ValidationError(Errors{{base.empty() ? "/" : base, "must be an object"}});
  }
  engine::Payload p;
  check_keys(j, {"mass_kg", "com_m", "inertia_kg_m2"}, base, errors);
  p.mass_kg = required_number(j, "mass_kg", base, errors, 0.0, false).value_or(0.0);
  if (auto c = optional_vec3(j, "com_m", base, errors)) p.com_m = *c;
  if (auto i = optional_inertia(j, "inertia_kg_m2", base, errors)) p.inertia_kg_m2 = *i;
  if (!errors.empty()) throw ValidationError(std::move(errors));
  p.validate();
  return p;
}

json payload_to_json(const engine::Payload& payload) {
  return {{"mass_kg", payload.mass_kg},
          {"com_m", vec_json(payload.com_m)},
          {"inertia_kg_m2", matrix_json(payload.inertia_kg_m2)}};
}

std::vector<std::string> builtin_robot_names() { return {"irb140"}; }

engine::RobotDescription builtin_robot(std::string_view name, const std::string& pointer) {
  if (name == "irb140") {
    const std::string* text = embedded_model("irb140.json");
    if (text == nullptr) throw std::logic_error("models/irb140.json is not embedded in the build");
    return irb140_from_model_file(*text);
  }
  std::string known;
  for (const std::string& n : builtin_robot_names()) known += (known.empty() ? "" : ", ") + n;
  throw ValidationError(Errors{
      {pointer, "unknown built-in robot '" + std::string(name) + "' (known: " + known + ")"}});
}

engine::RobotDescription resolve_robot_json(const json& value, const std::string& pointer) {
  if (value.is_string()) return builtin_robot(value.get<std::string>(), pointer);
  if (value.is_object()) return parse_robot_json(value, pointer);
  throw ValidationError(
      Errors{{pointer, "must be a built-in robot name or a robot description object"}});
}

}  // namespace optrack::api
