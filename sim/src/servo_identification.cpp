// Experiments on the velocity-reference robot and the fit of u = M q̈ + D q̇
// (servo_identification.hpp, docs/velocity-reference.md §3).
#include "optrack/sim/servo_identification.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <utility>

#include "joint_vectors.hpp"
#include "rng.hpp"

namespace optrack::sim {

namespace {

std::size_t periods(double duration_s, double period_s) {
  return static_cast<std::size_t>(std::llround(duration_s / period_s));
}

void check_signal_args(double amplitude, double duration_s, double period_s) {
  if (!std::isfinite(amplitude)) throw std::invalid_argument("amplitude_rad_s: must be finite");
  if (!(period_s > 0.0) || !std::isfinite(period_s)) throw std::invalid_argument("period_s: must be > 0");
  if (!(duration_s >= 0.0) || !std::isfinite(duration_s)) throw std::invalid_argument("duration_s: must be >= 0");
}

// Squared prediction errors of the three model forms over several records.
struct PredictionSums {
  double ss[3] = {0.0, 0.0, 0.0};
  double qd_ss = 0.0;
  std::size_t n = 0;
  void add(const engine::VelocityServoRecord& rec, const std::array<engine::VelocityServoModel, 3>& models,
           double period_s) {
    for (std::size_t m = 0; m < models.size(); ++m) {
      const double rms = engine::prediction_rms(models[m], period_s, rec);
      ss[m] += rms * rms * static_cast<double>(rec.u_rad_s.size());
    }
    for (std::size_t k = 1; k < rec.qd_rad_s.size(); ++k) qd_ss += rec.qd_rad_s[k] * rec.qd_rad_s[k];
    n += rec.u_rad_s.size();
  }
  ServoPredictionErrors errors() const {
    const double d = n > 0 ? static_cast<double>(n) : 1.0;
    return {std::sqrt(ss[0] / d), std::sqrt(ss[1] / d), std::sqrt(ss[2] / d), std::sqrt(qd_ss / d)};
  }
};

// M_s = c0 + c1 x over the table's successful fits (x = M_ii), D their mean; a constant when
// the inertias do not vary.
InertiaScaledServoModel fit_inertia_scaled(const std::vector<engine::VelocityServoFit>& fits,
                                           const std::vector<double>& inertia, double fallback_time_constant_s) {
  double sx = 0.0, sy = 0.0, sxx = 0.0, sxy = 0.0, sd = 0.0;
  int n = 0;
  for (std::size_t c = 0; c < fits.size(); ++c) {
    if (fits[c].status != engine::VelocityServoFitStatus::kOk) continue;
    const double x = inertia[c], y = fits[c].model.M_s;
    sx += x;
    sy += y;
    sxx += x * x;
    sxy += x * y;
    sd += fits[c].model.D;
    ++n;
  }
  InertiaScaledServoModel m;
  if (n == 0) {
    m.c0_s = fallback_time_constant_s;
    return m;
  }
  const double nn = static_cast<double>(n);
  const double var = sxx - sx * sx / nn;
  m.c1_s_per_kg_m2 = n >= 2 && var > 1e-12 * std::max(sxx, 1e-300) ? (sxy - sx * sy / nn) / var : 0.0;
  m.c0_s = (sy - m.c1_s_per_kg_m2 * sx) / nn;
  m.D = sd / nn;
  return m;
}

std::size_t nearest(const std::vector<Eigen::VectorXd>& table, const Eigen::VectorXd& q) {
  std::size_t best = 0;
  double best_d = std::numeric_limits<double>::infinity();
  for (std::size_t c = 0; c < table.size(); ++c) {
    const double d = (table[c] - q).squaredNorm();
    if (d < best_d) {
      best_d = d;
      best = c;
    }
  }
  return best;
}

// The model of a fit, or the nominal first-order model if the fit failed (prediction only).
engine::VelocityServoModel model_of(const engine::VelocityServoFit& fit, double fallback_time_constant_s) {
  if (fit.status == engine::VelocityServoFitStatus::kOk) return fit.model;
  return engine::VelocityServoModel{fallback_time_constant_s, 1.0};
}

}  // namespace

engine::VelocityServoRecord run_velocity_experiment(Scene& scene, const Eigen::VectorXd& q0, int joint,
                                                    std::span<const double> u, VelocityExperimentStats* stats) {
  const int n = scene.dof();
  if (joint < 0 || joint >= n) throw std::invalid_argument("joint: must be in [0, dof)");
  scene.reset(q0);
  const auto& limits = scene.options().robot.joints[joint].limits;
  const double tmax = std::max(std::abs(limits.torque_min), std::abs(limits.torque_max));
  VelocityExperimentStats local;
  VelocityExperimentStats& st = stats != nullptr ? *stats : local;
  st = VelocityExperimentStats{};
  engine::VelocityServoRecord rec;
  rec.u_rad_s.reserve(u.size());
  rec.qd_rad_s.reserve(u.size() + 1);
  rec.qd_rad_s.push_back(scene.qd()[joint]);
  if (stats != nullptr) st.qd_fine_rad_s.push_back(rec.qd_rad_s.back());
  Eigen::VectorXd ref = Eigen::VectorXd::Zero(n);
  for (double uk : u) {
    ref[joint] = uk;
    scene.set_velocity_reference(ref);
    rec.u_rad_s.push_back(uk);
    for (int s = 0; s < scene.options().control_period_steps; ++s) {
      scene.step();
      const Eigen::VectorXd qd = scene.qd();
      if (std::isfinite(tmax) && tmax > 0.0) {
        st.peak_torque_fraction = std::max(st.peak_torque_fraction, std::abs(scene.applied_torque()[joint]) / tmax);
      }
      for (int j = 0; j < n; ++j) {
        if (j != joint) st.max_other_joint_speed_rad_s = std::max(st.max_other_joint_speed_rad_s, std::abs(qd[j]));
      }
      if (stats != nullptr) st.qd_fine_rad_s.push_back(qd[joint]);
    }
    rec.qd_rad_s.push_back(scene.qd()[joint]);
  }
  st.saturated_steps = scene.velocity_servo().flags().saturated_steps[joint];
  return rec;
}

std::vector<double> step_signal(double amplitude_rad_s, double hold_s, double lead_s, double period_s) {
  check_signal_args(amplitude_rad_s, hold_s, period_s);
  check_signal_args(amplitude_rad_s, lead_s, period_s);
  std::vector<double> out(periods(lead_s, period_s), 0.0);
  for (double level : {amplitude_rad_s, -amplitude_rad_s, 0.0}) out.insert(out.end(), periods(hold_s, period_s), level);
  return out;
}

std::vector<double> chirp_signal(double amplitude_rad_s, double f0_hz, double f1_hz, double duration_s,
                                 double period_s) {
  check_signal_args(amplitude_rad_s, duration_s, period_s);
  if (!(f0_hz > 0.0) || !(f1_hz >= f0_hz)) throw std::invalid_argument("chirp: need 0 < f0_hz <= f1_hz");
  const std::size_t n = periods(duration_s, period_s);
  std::vector<double> out(n);
  // f(t) = f0 (f1/f0)^(t/T): phase = 2 pi f0 T / ln(f1/f0) ((f1/f0)^(t/T) - 1).
  const double ratio = f1_hz / f0_hz;
  for (std::size_t k = 0; k < n; ++k) {
    const double t = static_cast<double>(k) * period_s;
    const double phase = ratio > 1.0 ? 2.0 * std::numbers::pi * f0_hz * duration_s / std::log(ratio) *
                                           (std::pow(ratio, t / duration_s) - 1.0)
                                     : 2.0 * std::numbers::pi * f0_hz * t;
    out[k] = amplitude_rad_s * std::sin(phase);
  }
  return out;
}

std::vector<double> random_step_signal(double amplitude_rad_s, double min_hold_s, double max_hold_s,
                                       double duration_s, double period_s, std::uint64_t seed) {
  check_signal_args(amplitude_rad_s, duration_s, period_s);
  if (!(min_hold_s > 0.0) || !(max_hold_s >= min_hold_s)) {
    throw std::invalid_argument("random steps: need 0 < min_hold_s <= max_hold_s");
  }
  internal::Rng rng(seed);
  const std::size_t n = periods(duration_s, period_s);
  std::vector<double> out;
  out.reserve(n);
  while (out.size() < n) {
    const double level = rng.uniform(-amplitude_rad_s, amplitude_rad_s);
    const std::size_t hold = std::max<std::size_t>(1, periods(rng.uniform(min_hold_s, max_hold_s), period_s));
    for (std::size_t k = 0; k < hold && out.size() < n; ++k) out.push_back(level);
  }
  return out;
}

double step_time_constant(std::span<const double> qd, std::size_t step_index, std::size_t end_index, double dt_s) {
  if (end_index > qd.size() || step_index + 4 > end_index) throw std::invalid_argument("step_time_constant: bad range");
  const std::size_t tail = (end_index - step_index) / 4;
  double final_value = 0.0;
  for (std::size_t k = end_index - tail; k < end_index; ++k) final_value += qd[k];
  final_value /= static_cast<double>(tail);
  const double start = qd[step_index];
  const double target = start + (1.0 - std::exp(-1.0)) * (final_value - start);
  const double sign = final_value >= start ? 1.0 : -1.0;
  for (std::size_t k = step_index + 1; k < end_index; ++k) {
    if (sign * (qd[k] - target) >= 0.0) {
      const double prev = qd[k - 1];
      const double frac = qd[k] != prev ? (target - prev) / (qd[k] - prev) : 0.0;
      return (static_cast<double>(k - 1 - step_index) + frac) * dt_s;
    }
  }
  return 0.0;
}

engine::VelocityServoModel InertiaScaledServoModel::at(double inertia_kg_m2) const {
  return {std::max(c0_s + c1_s_per_kg_m2 * inertia_kg_m2, 1e-6), D};
}

void ServoIdentificationOptions::validate() const {
  auto positive = [](double v, const char* field) {
    internal::require_positive(v, std::string("ServoIdentificationOptions.") + field);
  };
  positive(step_amplitude_rad_s, "step_amplitude_rad_s");
  positive(step_hold_s, "step_hold_s");
  positive(chirp_amplitude_rad_s, "chirp_amplitude_rad_s");
  positive(chirp_start_hz, "chirp_start_hz");
  positive(chirp_end_hz, "chirp_end_hz");
  positive(chirp_duration_s, "chirp_duration_s");
  positive(validation_amplitude_rad_s, "validation_amplitude_rad_s");
  positive(validation_duration_s, "validation_duration_s");
  positive(validation_min_hold_s, "validation_min_hold_s");
  positive(validation_max_hold_s, "validation_max_hold_s");
  if (chirp_end_hz < chirp_start_hz) throw std::invalid_argument("ServoIdentificationOptions.chirp_end_hz: must be >= chirp_start_hz");
  if (validation_max_hold_s < validation_min_hold_s) {
    throw std::invalid_argument("ServoIdentificationOptions.validation_max_hold_s: must be >= validation_min_hold_s");
  }
  const int n = scene.robot.dof();
  for (std::size_t c = 0; c < configurations.size(); ++c) {
    if (configurations[c].size() != n || !configurations[c].allFinite()) {
      throw std::invalid_argument("ServoIdentificationOptions.configurations[" + std::to_string(c) +
                                  "]: must have dof finite entries");
    }
  }
  if (held_out_configuration.size() != 0 && (held_out_configuration.size() != n || !held_out_configuration.allFinite())) {
    throw std::invalid_argument("ServoIdentificationOptions.held_out_configuration: must have dof finite entries");
  }
}

std::vector<Eigen::VectorXd> default_servo_configurations() {
  Eigen::VectorXd a(6), b(6), c(6), d(6), e(6);
  a << 0.0, 0.0, 0.0, 0.0, 0.0, 0.0;        // calibration pose: upper arm up, forearm level
  b << 0.5, 0.6, -0.6, 0.8, 0.9, 0.5;       // reaching forward and down
  c << -0.5, -0.4, -1.2, -0.8, -0.7, -0.5;  // leaning back, forearm raised
  d << 1.0, 0.9, -0.2, -1.2, 1.3, -1.0;     // stretched far forward
  e << -1.0, 0.2, -2.0, 1.5, -1.2, 1.5;     // forearm folded up over the shoulder
  return {a, b, c, d, e};
}

Eigen::VectorXd default_held_out_configuration() {
  Eigen::VectorXd q(6);
  q << 0.2, 0.3, -0.4, 0.4, 0.5, 0.2;
  return q;
}

ServoIdentificationResult identify_velocity_servo(const ServoIdentificationOptions& options) {
  options.validate();
  ServoIdentificationResult result;
  result.configurations = options.configurations.empty() ? default_servo_configurations() : options.configurations;
  result.held_out_configuration =
      options.held_out_configuration.size() == 0 ? default_held_out_configuration() : options.held_out_configuration;
  const int n = options.scene.robot.dof();
  for (std::size_t c = 0; c < result.configurations.size(); ++c) {
    if (result.configurations[c].size() != n) {
      throw std::invalid_argument("ServoIdentificationOptions.configurations: the defaults are for a 6-joint robot");
    }
  }
  if (result.held_out_configuration.size() != n) {
    throw std::invalid_argument("ServoIdentificationOptions.held_out_configuration: the default is for a 6-joint robot");
  }
  Scene scene(options.scene);
  const double h = options.scene.step_s * options.scene.control_period_steps;
  result.period_s = h;
  const double nominal_t = options.scene.velocity_servo.time_constant_s;
  // At rest before the first step long enough for the PI to settle what the servo model gets
  // wrong statically (an unmodelled payload's gravity), so that the step starts from rest.
  const double lead_s = 0.1;
  const std::vector<double> steps = step_signal(options.step_amplitude_rad_s, options.step_hold_s, lead_s, h);
  const std::vector<double> chirp = chirp_signal(options.chirp_amplitude_rad_s, options.chirp_start_hz,
                                                 options.chirp_end_hz, options.chirp_duration_s, h);
  const std::size_t lead = steps.size() - 3 * periods(options.step_hold_s, h);
  const std::size_t steps_per_period = static_cast<std::size_t>(options.scene.control_period_steps);
  Eigen::MatrixXd mass(n, n);
  auto joint_inertia = [&](const Eigen::VectorXd& q, int j) {
    scene.model().mass_matrix(q, mass);
    return mass(j, j);
  };

  for (int j = 0; j < n; ++j) {
    ServoJointIdentification out;
    std::vector<engine::VelocityServoRecord> all;
    std::vector<std::vector<engine::VelocityServoRecord>> per_config(result.configurations.size());
    auto note = [&out](const VelocityExperimentStats& st) {
      out.saturated_steps += st.saturated_steps;
      out.peak_torque_fraction = std::max(out.peak_torque_fraction, st.peak_torque_fraction);
      out.max_other_joint_speed_rad_s = std::max(out.max_other_joint_speed_rad_s, st.max_other_joint_speed_rad_s);
    };
    for (std::size_t c = 0; c < result.configurations.size(); ++c) {
      VelocityExperimentStats st;
      per_config[c].push_back(run_velocity_experiment(scene, result.configurations[c], j, steps, &st));
      note(st);
      out.step_time_constant_s.push_back(step_time_constant(
          st.qd_fine_rad_s, lead * steps_per_period, (lead + periods(options.step_hold_s, h)) * steps_per_period,
          options.scene.step_s));
      per_config[c].push_back(run_velocity_experiment(scene, result.configurations[c], j, chirp, &st));
      note(st);
      all.insert(all.end(), per_config[c].begin(), per_config[c].end());
      out.per_configuration.push_back(engine::fit_velocity_servo(per_config[c], h));
      out.inertia_kg_m2.push_back(joint_inertia(result.configurations[c], j));
    }
    out.constant = engine::fit_velocity_servo(all, h);
    out.inertia_scaled = fit_inertia_scaled(out.per_configuration, out.inertia_kg_m2, nominal_t);

    // Held-out experiments: random steps (their own seed per joint and configuration).
    const engine::VelocityServoModel constant = model_of(out.constant, nominal_t);
    const std::uint64_t base = options.seed * 1000003ULL + static_cast<std::uint64_t>(j) * 101ULL;
    auto validate_at = [&](const Eigen::VectorXd& q, std::uint64_t seed, PredictionSums& sums) {
      const std::vector<double> u =
          random_step_signal(options.validation_amplitude_rad_s, options.validation_min_hold_s,
                             options.validation_max_hold_s, options.validation_duration_s, h, seed);
      VelocityExperimentStats st;
      const engine::VelocityServoRecord rec = run_velocity_experiment(scene, q, j, u, &st);
      note(st);
      const engine::VelocityServoModel table =
          model_of(out.per_configuration[nearest(result.configurations, q)], nominal_t);
      const engine::VelocityServoModel scaled = out.inertia_scaled.at(joint_inertia(q, j));
      sums.add(rec, {constant, table, scaled}, h);
    };
    PredictionSums in_table, held_out;
    for (std::size_t c = 0; c < result.configurations.size(); ++c) {
      validate_at(result.configurations[c], base + c, in_table);
    }
    validate_at(result.held_out_configuration, base + 97, held_out);
    out.held_out_inertia_kg_m2 = joint_inertia(result.held_out_configuration, j);
    out.table_configurations = in_table.errors();
    out.held_out_configuration = held_out.errors();
    result.joints.push_back(std::move(out));
  }
  return result;
}

}  // namespace optrack::sim
