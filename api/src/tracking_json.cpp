#include "optrack/api/tracking_json.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "json_util.hpp"

namespace optrack::api {

namespace {

nlohmann::json num(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

nlohmann::json vec(const Eigen::VectorXd& v) {
  nlohmann::json a = nlohmann::json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(num(v[i]));
  return a;
}

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

}  // namespace

std::string tracking_summary(const engine::TrackingResult& r) {
  std::string sum;
  if (r.reached_end) {
    const double over = r.traverse_time_s - r.planned_time_s;
    sum = "traverse " + fmt("%.4f", r.traverse_time_s) + " s vs planned " + fmt("%.4f", r.planned_time_s) +
          " s (" + fmt("%+.2f", 100.0 * over / r.planned_time_s) + " %)";
  } else {
    sum = "end not reached (" + std::string(engine::to_string(r.status)) + ")";
  }
  const std::size_t shown = std::min<std::size_t>(r.slowdowns.size(), 3);
  for (std::size_t k = 0; k < shown; ++k) {
    const engine::Slowdown& s = r.slowdowns[k];
    sum += k == 0 ? "; biggest losses: " : ", ";
    sum += fmt("%.4f", s.time_lost_s) + " s " + engine::to_string(s.reason);
    if (s.joint >= 0) sum += " joint " + std::to_string(s.joint + 1);  // axis number, as in the JSON
    sum += " on sigma [" + fmt("%.3f", s.sigma_begin) + ", " + fmt("%.3f", s.sigma_end) + "]";
  }
  return sum;
}

std::string tracking_message(const sim::TrackingRunResult& r) {
  // An invalid session, an e-stop or a run that ended short say so themselves.
  if (r.status == sim::TrackingRunStatus::kError || r.status == sim::TrackingRunStatus::kEstopped ||
      !r.tracking.message.empty()) {
    return r.message;
  }
  const std::string sum = tracking_summary(r.tracking);
  return r.message.empty() ? sum : sum + "; " + r.message;
}

bool tracking_range::period_s(double h) {
  return h >= 0.001 && h <= 0.02 && std::abs(h - 0.001 * std::round(h / 0.001)) <= 1e-9 * h;
}

std::optional<engine::LambdaLaw> lambda_law_from_string(const std::string& name) {
  for (const auto law : {engine::LambdaLaw::kRatio, engine::LambdaLaw::kRate, engine::LambdaLaw::kNone}) {
    if (name == engine::to_string(law)) return law;
  }
  return std::nullopt;
}

TrackingRequest parse_tracking_request(const nlohmann::json& j, int dof) {
  if (!j.is_object()) throw ValidationError(std::vector<FieldError>{{"/", "must be a JSON object"}});
  std::vector<FieldError> errors;
  TrackingRequest r;
  // Strict (docs/api.md, "Strict objects"): every member moves or supervises the robot, and a
  // misspelt one ("max_deviation", "pvc": {"torque_reserv": 0.3}) left the robot moving without
  // the supervision or reserve asked for (outside check oc14).
  internal::check_known_members(j, {"optimisation_id", "pace", "max_deviation_m", "ring_inner_radius_m", "pvc",
                                    "disturbances"},
                                "", errors);
  r.optimisation_id = internal::optional_string(j, "optimisation_id", "", errors).value_or("");
  if (r.optimisation_id.empty()) errors.push_back({"/optimisation_id", "is required"});
  auto& o = r.options;
  if (auto p = j.find("pvc"); p != j.end() && !p->is_null()) {
    if (!p->is_object()) {
      errors.push_back({"/pvc", "must be an object"});
    } else {
      internal::check_known_members(*p, {"alpha", "torque_reserve", "period_s", "lambda_law", "lambda_min",
                                         "disturbance_compensation"},
                                    "/pvc", errors);
      if (auto a = internal::optional_number(*p, "alpha", "/pvc", errors)) {
        if (!(*a > 0 && *a <= 1000)) errors.push_back({"/pvc/alpha", "must be in (0, 1000]"});
        o.alpha = *a;
      }
      if (auto t = internal::optional_number(*p, "torque_reserve", "/pvc", errors)) {
        if (!tracking_range::torque_reserve(*t)) errors.push_back({"/pvc/torque_reserve", "must be in [0, 0.5)"});
        o.torque_reserve = *t;
      }
      if (auto h = internal::optional_number(*p, "period_s", "/pvc", errors)) {
        // (0.0015 passed here and failed only when the session ran, outside check #12)
        if (!tracking_range::period_s(*h)) {
          errors.push_back({"/pvc/period_s",
                            "must be a whole number of milliseconds (the robot's 1 ms physics step) in [0.001, 0.02] s"});
        }
        o.period_s = *h;
      }
      if (auto name = internal::optional_string(*p, "lambda_law", "/pvc", errors)) {
        if (const auto law = lambda_law_from_string(*name)) {
          o.pvc.lambda.law = *law;
        } else {
          errors.push_back({"/pvc/lambda_law", "must be one of ratio, rate, none"});
        }
      }
      if (auto lm = internal::optional_number(*p, "lambda_min", "/pvc", errors)) {
        if (!(*lm > 0 && *lm <= 1)) errors.push_back({"/pvc/lambda_min", "must be in (0, 1]"});
        o.pvc.lambda.lambda_min = *lm;
      }
      if (auto dc = p->find("disturbance_compensation"); dc != p->end() && !dc->is_null()) {
        if (!dc->is_boolean()) {
          errors.push_back({"/pvc/disturbance_compensation", "must be true or false"});
        } else {
          o.pvc.disturbance_compensation = dc->get<bool>();
        }
      }
    }
  }
  if (auto d = j.find("disturbances"); d != j.end() && !d->is_null()) {
    if (!d->is_object()) {
      errors.push_back({"/disturbances", "must be an object"});
    } else {
      internal::check_known_members(*d, {"payload_kg", "payload_com_m", "inertia_error", "friction_error",
                                         "servo_time_constant_error", "torque_pulses"},
                                    "/disturbances", errors);
      if (auto m = internal::optional_number(*d, "payload_kg", "/disturbances", errors)) {
        if (!tracking_range::payload_kg(*m)) errors.push_back({"/disturbances/payload_kg", "must be in [0, 20] kg"});
        o.payload.mass_kg = *m;
        o.payload.com_m = Eigen::Vector3d(0, 0, 0.05);
      }
      const auto com = internal::optional_vector(*d, "payload_com_m", "/disturbances", errors, 3);
      if (!com.empty()) {
        if (com.size() != 3) errors.push_back({"/disturbances/payload_com_m", "must be [x, y, z]"});
        else o.payload.com_m = Eigen::Vector3d(com[0], com[1], com[2]);
      }
      if (auto e = internal::optional_number(*d, "inertia_error", "/disturbances", errors)) {
        if (!tracking_range::inertia_error(*e)) errors.push_back({"/disturbances/inertia_error", "must be in (-0.9, 5]"});
        o.inertia_scale = 1.0 + *e;
      }
      if (auto e = internal::optional_number(*d, "servo_time_constant_error", "/disturbances", errors)) {
        if (!tracking_range::servo_time_constant_error(*e)) {
          errors.push_back({"/disturbances/servo_time_constant_error", "must be in [-0.9, 5]"});
        }
        o.servo_time_constant_scale = 1.0 + *e;
      }
      if (auto e = internal::optional_number(*d, "friction_error", "/disturbances", errors)) {
        if (!tracking_range::friction_error(*e)) errors.push_back({"/disturbances/friction_error", "must be in [-1, 5]"});
        o.friction_scale = 1.0 + *e;
      }
      if (auto p = d->find("torque_pulses"); p != d->end() && !p->is_null()) {
        if (!p->is_array() || p->size() > 100) {
          errors.push_back({"/disturbances/torque_pulses", "must be an array (at most 100)"});
        } else {
          for (size_t i = 0; i < p->size(); ++i) {
            const std::string ptr = "/disturbances/torque_pulses/" + std::to_string(i);
            const auto& e = (*p)[i];
            if (!e.is_object()) {
              errors.push_back({ptr, "must be an object"});
              continue;
            }
            internal::check_known_members(e, {"start_s", "duration_s", "torque_N_m"}, ptr, errors);
            engine::TorquePulse pulse;
            pulse.start_s = internal::optional_number(e, "start_s", ptr, errors).value_or(-1);
            pulse.duration_s = internal::optional_number(e, "duration_s", ptr, errors).value_or(-1);
            const auto tau = internal::optional_vector(e, "torque_N_m", ptr, errors, 64);
            // A disturbance is a test of the controller, not of the simulation's arithmetic: a
            // push of at most 10 kN m for at most an hour (a 1e308 one ran off to nowhere).
            if (!(pulse.start_s >= 0 && pulse.start_s <= 3600)) {
              errors.push_back({ptr + "/start_s", "is required, in [0, 3600] s"});
            }
            if (!(pulse.duration_s > 0 && pulse.duration_s <= 3600)) {
              errors.push_back({ptr + "/duration_s", "is required, in (0, 3600] s"});
            }
            bool bounded = true;
            for (double t : tau) bounded = bounded && std::abs(t) <= 1e4;
            if (static_cast<int>(tau.size()) != dof) {
              errors.push_back({ptr + "/torque_N_m", "must have one entry per joint (" + std::to_string(dof) + ")"});
            } else if (!bounded) {
              errors.push_back({ptr + "/torque_N_m", "each entry must be in [-10000, 10000] N m"});
            } else {
              pulse.torque_N_m = Eigen::Map<const Eigen::VectorXd>(tau.data(), dof);
              o.disturbances.push_back(pulse);
            }
          }
        }
      }
    }
  }
  if (auto ring = internal::optional_number(j, "ring_inner_radius_m", "", errors)) {
    if (!(*ring > 0 && *ring < 0.1)) errors.push_back({"/ring_inner_radius_m", "must be in (0, 0.1) m"});
    o.ring_inner_radius_m = *ring;
  }
  if (auto dev = internal::optional_number(j, "max_deviation_m", "", errors)) {
    if (!tracking_range::max_deviation_m(*dev)) {
      errors.push_back({"/max_deviation_m", "must be in [0, 1] m (0 = no path supervision)"});
    }
    o.max_deviation_m = *dev;
  }
  if (auto pace = internal::optional_string(j, "pace", "", errors)) {
    if (*pace == "realtime") r.realtime = true;
    else if (*pace != "fast") errors.push_back({"/pace", "must be fast or realtime"});
  }
  if (!errors.empty()) throw ValidationError(std::move(errors));
  return r;
}

nlohmann::json tracking_figures_json(const sim::TrackingRunResult& r) {
  const engine::TrackingResult& t = r.tracking;
  nlohmann::json j;
  j["status"] = sim::to_string(r.status);
  j["message"] = tracking_message(r);
  if (r.status == sim::TrackingRunStatus::kError) return j;
  // What stopped the session on the robot's side: its own fault (an EGM controller's state,
  // missed feedback) or the path supervision's (docs/tracking.md); null if none.
  j["robot_fault"] = r.robot_fault.empty() ? nlohmann::json(nullptr) : nlohmann::json(r.robot_fault);
  j["reached_end"] = t.reached_end;
  j["traverse_time_s"] = num(t.traverse_time_s);
  j["planned_time_s"] = t.planned_time_s;
  j["pure_time_s"] = t.pure_time_s ? num(*t.pure_time_s) : nlohmann::json(nullptr);
  j["time_vs_planned"] = t.planned_time_s > 0.0 ? num(t.traverse_time_s / t.planned_time_s - 1.0) : nlohmann::json(nullptr);
  j["time_vs_pure"] = t.pure_time_s ? num(t.traverse_time_s / *t.pure_time_s - 1.0) : nlohmann::json(nullptr);
  j["true_model_time_s"] = t.true_model_time_s ? num(*t.true_model_time_s) : nlohmann::json(nullptr);
  j["time_vs_true_model"] =
      t.true_model_time_s ? num(t.traverse_time_s / *t.true_model_time_s - 1.0) : nlohmann::json(nullptr);
  j["settle_time_s"] = t.settle_time_s ? num(*t.settle_time_s) : nlohmann::json(nullptr);
  j["end_speed"] = t.end_speed;
  // At the tip (docs/tracking.md, "Deviation"): from the identified path, its spline share
  // and its tracking share; the flange's for comparison.
  j["tip_in_tool_m"] = t.has_tcp ? vec(t.tip_in_tool_m) : nlohmann::json(nullptr);
  j["max_deviation_m"] = num(t.max_deviation_m);
  j["rms_deviation_m"] = num(t.rms_deviation_m);
  j["spline_deviation_max_m"] = num(t.spline_deviation_max_m);
  j["spline_deviation_rms_m"] = num(t.spline_deviation_rms_m);
  j["tracking_deviation_max_m"] = num(t.tracking_deviation_max_m);
  j["tracking_deviation_rms_m"] = num(t.tracking_deviation_rms_m);
  j["flange_deviation_max_m"] = num(t.flange_deviation_max_m);
  j["flange_deviation_rms_m"] = num(t.flange_deviation_rms_m);
  j["max_end_overshoot_m"] = num(t.max_end_overshoot_m);
  j["ring_min_clearance_m"] = num(t.ring_min_clearance_m);
  j["saturation_fraction"] = t.saturation_fraction;
  j["limit_fraction"] = t.limit_fraction;
  j["planned_limit_fraction"] = t.planned_limit_fraction;
  j["max_tracking_error_rad"] = vec(t.max_tracking_error_rad);
  j["lambda_min"] = t.lambda_min;
  j["torque_violations"] = t.torque_violations;
  // The commanded signal (docs/formats.md §7.2): in velocity-reference mode the "torque" figures
  // (saturation, limits, violations, the log's tau) are about u, and the servo's own torque
  // saturation is counted separately.
  j["control"] = engine::to_string(r.control);
  j["control_violations"] = t.torque_violations;
  j["servo_saturated_steps"] = r.servo_saturated_steps;
  j["max_torque_ratio"] = t.max_torque_ratio;
  j["max_velocity_ratio"] = t.max_velocity_ratio;
  j["velocity_excess_periods"] = t.velocity_excess_periods;
  j["realtime_factor"] = r.realtime_factor;
  j["wall_time_s"] = r.wall_time_s;
  j["sim_time_s"] = t.run_time_s;
  j["slowdown_summary"] = tracking_summary(t);
  j["time_lost_per_joint_s"] = vec(t.time_lost_per_joint_s);
  nlohmann::json slow = nlohmann::json::array();
  for (const auto& s : t.slowdowns) {
    slow.push_back({{"reason", engine::to_string(s.reason)},
                    {"joint", s.joint >= 0 ? nlohmann::json(s.joint + 1) : nlohmann::json(nullptr)},
                    {"sigma_begin", s.sigma_begin}, {"sigma_end", s.sigma_end}, {"time_lost_s", s.time_lost_s}});
  }
  j["slowdowns"] = std::move(slow);
  if (r.estop.triggered) {
    j["estop"] = {{"poll_time_s", r.estop.poll_time_s},
                  {"effect_time_s", r.estop.effect_time_s},
                  {"sigma", r.estop.sigma},
                  {"speed_at_estop_rad_s", r.estop.speed_at_estop_rad_s},
                  {"time_to_rest_s", num(r.estop.time_to_rest_s)},
                  {"motion_after_rad", r.estop.motion_after_rad}};
  }
  return j;
}

nlohmann::json tracking_sample_json(const engine::TrackingSample& s) {
  return {{"t_s", s.t_s}, {"sigma", s.sigma}, {"sigma_dot", s.sigma_dot}, {"sigma_ddot", s.sigma_ddot},
          {"bound_min", num(s.bound_min)}, {"bound_max", num(s.bound_max)}, {"lambda", s.lambda},
          {"q", vec(s.q)}, {"q_ref", vec(s.q_ref)}, {"tau", vec(s.tau)}, {"deviation_m", num(s.deviation_m)},
          {"tcp_m", vec(s.tcp_m)}};
}

nlohmann::json tracking_log_json(const engine::TrackingResult& r) {
  nlohmann::json t = nlohmann::json::array(), sigma = t, sd = t, sdd = t, bmin = t, bmax = t, lam = t,
                 q = t, qref = t, tau = t, dev = t, tcp = t, cmd = t, xref = t, tnom = t, lim = t, resid = t;
  for (const auto& s : r.log) {
    t.push_back(s.t_s);
    sigma.push_back(s.sigma);
    sd.push_back(s.sigma_dot);
    sdd.push_back(s.sigma_ddot);
    bmin.push_back(num(s.bound_min));
    bmax.push_back(num(s.bound_max));
    lam.push_back(s.lambda);
    q.push_back(vec(s.q));
    qref.push_back(vec(s.q_ref));
    tau.push_back(vec(s.tau));
    dev.push_back(num(s.deviation_m));
    tcp.push_back(vec(s.tcp_m));
    cmd.push_back(num(s.command));
    xref.push_back(num(s.x_ref));
    tnom.push_back(num(s.t_nominal));
    resid.push_back(num(s.model_residual));
    nlohmann::json l = nlohmann::json::array();
    for (Eigen::Index i = 0; i < s.at_limit.size(); ++i) l.push_back(s.at_limit[i]);
    lim.push_back(std::move(l));
  }
  return {{"t", t}, {"sigma", sigma}, {"sigma_dot", sd}, {"sigma_ddot", sdd}, {"sigma_ddot_min", bmin},
          {"sigma_ddot_max", bmax}, {"lambda", lam}, {"q", q}, {"q_ref", qref}, {"tau", tau},
          {"deviation_m", dev}, {"tcp_m", tcp}, {"command", cmd}, {"x_ref", xref}, {"t_nominal", tnom},
          {"at_limit", lim}, {"model_residual", resid}};
}

std::string tracking_log_csv(const engine::TrackingResult& r) {
  std::ostringstream o;
  o.precision(10);
  const int n = r.log.empty() ? 0 : static_cast<int>(r.log.front().q.size());
  o << "t,sigma,sigma_dot,sigma_ddot,bound_min,bound_max,command,lambda,x_ref,t_nominal";
  for (const char* v : {"q", "q_ref", "tau", "at_limit"}) {
    for (int i = 1; i <= n; ++i) o << "," << v << i;
  }
  o << ",tcp_x,tcp_y,tcp_z,deviation_m,model_residual\n";
  for (const engine::TrackingSample& s : r.log) {
    o << s.t_s << "," << s.sigma << "," << s.sigma_dot << "," << s.sigma_ddot << "," << s.bound_min << ","
      << s.bound_max << "," << s.command << "," << s.lambda << "," << s.x_ref << "," << s.t_nominal;
    for (const Eigen::VectorXd* v : {&s.q, &s.q_ref, &s.tau}) {
      for (int i = 0; i < n; ++i) o << "," << (i < v->size() ? (*v)[i] : NAN);
    }
    for (int i = 0; i < n; ++i) o << "," << (i < s.at_limit.size() ? s.at_limit[i] : 0);
    o << "," << s.tcp_m.x() << "," << s.tcp_m.y() << "," << s.tcp_m.z() << "," << s.deviation_m << "," << s.model_residual << "\n";
  }
  return o.str();
}

}  // namespace optrack::api
