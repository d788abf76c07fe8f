#include "optrack/api/servo_model_json.hpp"

#include <cmath>
#include <string>
#include <utility>

#include "json_util.hpp"

namespace optrack::api {

namespace {

nlohmann::json vec(const Eigen::VectorXd& v) { return std::vector<double>(v.data(), v.data() + v.size()); }

nlohmann::json model_json(const engine::VelocityServoModel& m) {
  return {{"M_s", m.M_s}, {"D", m.D}, {"time_constant_s", m.time_constant_s()}};
}

nlohmann::json errors_json(const sim::ServoPredictionErrors& e) {
  return {{"constant_rad_s", e.constant_rad_s},
          {"table_rad_s", e.table_rad_s},
          {"inertia_scaled_rad_s", e.inertia_scaled_rad_s},
          {"qd_rms_rad_s", e.qd_rms_rad_s}};
}

nlohmann::json fit_json(const engine::VelocityServoFit& f) {
  nlohmann::json j{{"status", engine::to_string(f.status)},
                   {"samples", f.samples},
                   {"residual_rms_rad_s", f.residual_rms_rad_s},
                   {"a", f.a},
                   {"b", f.b}};
  return j;
}

// {"M_s", "D"} at `ptr`, both finite and > 0.
engine::VelocityServoModel parse_model(const nlohmann::json& j, const std::string& ptr, std::vector<FieldError>& errors) {
  engine::VelocityServoModel m;
  if (!j.is_object()) {
    errors.push_back({ptr, "must be an object {\"M_s\", \"D\"}"});
    return m;
  }
  for (auto [key, out] : {std::pair{"M_s", &m.M_s}, std::pair{"D", &m.D}}) {
    const auto v = internal::optional_number(j, key, ptr, errors);
    if (!v) {
      if (!j.contains(key)) errors.push_back({ptr + "/" + key, "is required"});
    } else if (!(*v > 0.0)) {
      errors.push_back({ptr + "/" + key, "must be > 0"});
    } else {
      *out = *v;
    }
  }
  return m;
}

}  // namespace

nlohmann::json servo_model_json(const sim::ServoIdentificationResult& result,
                                const sim::ServoIdentificationOptions& options,
                                const engine::RobotDescription& robot) {
  nlohmann::json joints = nlohmann::json::array();
  nlohmann::json fits = nlohmann::json::array();
  for (std::size_t i = 0; i < result.joints.size(); ++i) {
    const sim::ServoJointIdentification& ji = result.joints[i];
    nlohmann::json j = model_json(ji.constant.model);
    j["name"] = robot.joints[i].name;
    joints.push_back(j);
    nlohmann::json per_config = nlohmann::json::array();
    for (const auto& f : ji.per_configuration) per_config.push_back(fit_json(f));
    fits.push_back({{"name", robot.joints[i].name},
                    {"constant", fit_json(ji.constant)},
                    {"per_configuration", per_config},
                    {"inertia_kg_m2", ji.inertia_kg_m2},
                    {"held_out_inertia_kg_m2", ji.held_out_inertia_kg_m2},
                    {"prediction_rms_table_configurations", errors_json(ji.table_configurations)},
                    {"prediction_rms_held_out_configuration", errors_json(ji.held_out_configuration)},
                    {"step_time_constant_s", ji.step_time_constant_s},
                    {"saturated_steps", ji.saturated_steps},
                    {"peak_torque_fraction", ji.peak_torque_fraction},
                    {"max_other_joint_speed_rad_s", ji.max_other_joint_speed_rad_s}});
  }
  nlohmann::json scaled = nlohmann::json::array();
  for (std::size_t i = 0; i < result.joints.size(); ++i) {
    const sim::InertiaScaledServoModel& m = result.joints[i].inertia_scaled;
    scaled.push_back({{"name", robot.joints[i].name},
                      {"c0_s", m.c0_s},
                      {"c1_s_per_kg_m2", m.c1_s_per_kg_m2},
                      {"D", m.D}});
  }
  nlohmann::json table = nlohmann::json::array();
  for (std::size_t c = 0; c < result.configurations.size(); ++c) {
    nlohmann::json models = nlohmann::json::array();
    for (const auto& ji : result.joints) models.push_back(model_json(ji.per_configuration[c].model));
    table.push_back({{"q_rad", vec(result.configurations[c])}, {"joints", models}});
  }
  const sim::VelocityServoOptions& servo = options.scene.velocity_servo;
  return {{"format", kServoModelFormat},
          {"control", "velocity_reference"},
          {"model", "u = M qdd + D qd per joint (u: joint velocity reference [rad/s])"},
          {"robot", robot.name},
          {"period_s", result.period_s},
          {"joints", joints},
          {"configurations", table},
          {"inertia_scaled",
           {{"form", "M_s(q) = c0_s + c1_s_per_kg_m2 * M_ii(q), D constant; M_ii: the joint's inertia in "
                     "the robot model with the tool (armature on the diagonal)"},
            {"joints", scaled}}},
          {"servo",
           {{"time_constant_s", servo.time_constant_s},
            {"inertia", sim::to_string(servo.inertia)},
            {"unmodelled_payload_kg",
             servo.model_payload && options.scene.tool
                 ? options.scene.tool->mass.mass_kg - servo.model_payload->mass_kg
                 : 0.0},
            {"feedback_bandwidth_hz", servo.feedback_bandwidth_hz},
            {"damping_ratio", servo.damping_ratio},
            {"step_s", options.scene.step_s}}},
          {"fit",
           {{"method",
             "least squares of qd[k+1] = a qd[k] + b u[k] (u held over the period), M = -D h / ln a, "
             "D = (1 - a) / b; steps and chirps per joint with the other joints held (u = 0)"},
            {"experiments",
             {{"step_amplitude_rad_s", options.step_amplitude_rad_s},
              {"step_hold_s", options.step_hold_s},
              {"chirp_amplitude_rad_s", options.chirp_amplitude_rad_s},
              {"chirp_start_hz", options.chirp_start_hz},
              {"chirp_end_hz", options.chirp_end_hz},
              {"chirp_duration_s", options.chirp_duration_s},
              {"validation", "random steps"},
              {"validation_amplitude_rad_s", options.validation_amplitude_rad_s},
              {"validation_duration_s", options.validation_duration_s},
              {"validation_hold_s", {options.validation_min_hold_s, options.validation_max_hold_s}},
              {"seed", options.seed}}},
            {"held_out_configuration_rad", vec(result.held_out_configuration)},
            {"joints", fits}}}};
}

ServoModelFile parse_servo_model_json(const nlohmann::json& j) {
  std::vector<FieldError> errors;
  ServoModelFile out;
  if (!j.is_object()) throw ValidationError(std::vector<FieldError>{{"", "must be a JSON object"}});
  if (const auto control = internal::optional_string(j, "control", "", errors); control != "velocity_reference") {
    errors.push_back({"/control", "must be \"velocity_reference\""});
  }
  if (const auto p = internal::optional_number(j, "period_s", "", errors)) {
    if (!(*p > 0.0 && *p <= 1.0)) errors.push_back({"/period_s", "must be in (0, 1] s"});
    out.period_s = *p;
  } else if (!j.contains("period_s")) {
    errors.push_back({"/period_s", "is required"});
  }
  if (!j.contains("joints") || !j["joints"].is_array() || j["joints"].empty()) {
    errors.push_back({"/joints", "must be a non-empty array"});
  } else {
    for (std::size_t i = 0; i < j["joints"].size(); ++i) {
      const std::string ptr = "/joints/" + std::to_string(i);
      const nlohmann::json& ji = j["joints"][i];
      out.joints.push_back(parse_model(ji, ptr, errors));
      out.joint_names.push_back(ji.is_object() ? internal::optional_string(ji, "name", ptr, errors).value_or("") : "");
    }
  }
  if (j.contains("configurations") && !j["configurations"].is_null()) {
    const nlohmann::json& cs = j["configurations"];
    if (!cs.is_array()) {
      errors.push_back({"/configurations", "must be an array"});
    } else {
      for (std::size_t c = 0; c < cs.size(); ++c) {
        const std::string ptr = "/configurations/" + std::to_string(c);
        const std::vector<double> q = internal::optional_vector(cs[c], "q_rad", ptr, errors, 64);
        if (q.size() != out.joints.size()) errors.push_back({ptr + "/q_rad", "must have one entry per joint"});
        std::vector<engine::VelocityServoModel> row;
        if (!cs[c].contains("joints") || !cs[c]["joints"].is_array() || cs[c]["joints"].size() != out.joints.size()) {
          errors.push_back({ptr + "/joints", "must have one model per joint"});
        } else {
          for (std::size_t i = 0; i < out.joints.size(); ++i) {
            row.push_back(parse_model(cs[c]["joints"][i], ptr + "/joints/" + std::to_string(i), errors));
          }
        }
        out.configurations.push_back(Eigen::Map<const Eigen::VectorXd>(q.data(), static_cast<Eigen::Index>(q.size())));
        out.table.push_back(std::move(row));
      }
    }
  }
  if (!errors.empty()) throw ValidationError(std::move(errors));
  return out;
}

}  // namespace optrack::api
