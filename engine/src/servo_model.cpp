// Least-squares fit of u = M q̈ + D q̇ in its exact zero-order-hold form (servo_model.hpp).
#include "optrack/engine/servo_model.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace optrack::engine {

const char* to_string(VelocityServoFitStatus status) {
  switch (status) {
    case VelocityServoFitStatus::kOk: return "ok";
    case VelocityServoFitStatus::kTooFewSamples: return "too_few_samples";
    case VelocityServoFitStatus::kIllConditioned: return "ill_conditioned";
    case VelocityServoFitStatus::kNotFirstOrder: return "not_first_order";
  }
  return "unknown";
}

namespace {

void check_record(const VelocityServoRecord& r, std::size_t index) {
  if (r.qd_rad_s.size() != r.u_rad_s.size() + 1) {
    throw std::invalid_argument("records[" + std::to_string(index) +
                                "]: qd_rad_s must have one entry more than u_rad_s");
  }
}

}  // namespace

VelocityServoFit fit_velocity_servo(std::span<const VelocityServoRecord> records, double period_s) {
  if (!(period_s > 0.0) || !std::isfinite(period_s)) throw std::invalid_argument("period_s: must be > 0");
  // Normal equations of [q̇k uk] [a b]^T = q̇k+1.
  double sxx = 0.0, sxu = 0.0, suu = 0.0, sxy = 0.0, suy = 0.0;
  int n = 0;
  for (std::size_t r = 0; r < records.size(); ++r) {
    check_record(records[r], r);
    const auto& u = records[r].u_rad_s;
    const auto& qd = records[r].qd_rad_s;
    for (std::size_t k = 0; k < u.size(); ++k) {
      sxx += qd[k] * qd[k];
      sxu += qd[k] * u[k];
      suu += u[k] * u[k];
      sxy += qd[k] * qd[k + 1];
      suy += u[k] * qd[k + 1];
      ++n;
    }
  }
  VelocityServoFit fit;
  fit.samples = n;
  if (n < 3) return fit;
  const double det = sxx * suu - sxu * sxu;
  // Relative conditioning of the 2x2 Gram matrix: det / (trace^2 / 4) is 1 for orthogonal,
  // equally scaled regressors and 0 for collinear ones.
  const double trace = sxx + suu;
  if (!(trace > 0.0) || det < 1e-10 * trace * trace) {
    fit.status = VelocityServoFitStatus::kIllConditioned;
    return fit;
  }
  fit.a = (suu * sxy - sxu * suy) / det;
  fit.b = (sxx * suy - sxu * sxy) / det;
  double ss = 0.0;
  for (const auto& rec : records) {
    for (std::size_t k = 0; k < rec.u_rad_s.size(); ++k) {
      const double e = rec.qd_rad_s[k + 1] - fit.a * rec.qd_rad_s[k] - fit.b * rec.u_rad_s[k];
      ss += e * e;
    }
  }
  fit.residual_rms_rad_s = std::sqrt(ss / n);
  if (!(fit.a > 0.0 && fit.a < 1.0) || !(fit.b > 0.0)) {
    fit.status = VelocityServoFitStatus::kNotFirstOrder;
    return fit;
  }
  // a = exp(-D h / M), b = (1 - a) / D.
  fit.model.D = (1.0 - fit.a) / fit.b;
  fit.model.M_s = -fit.model.D * period_s / std::log(fit.a);
  fit.status = VelocityServoFitStatus::kOk;
  return fit;
}

std::vector<double> predict_velocity(const VelocityServoModel& model, double period_s,
                                     const VelocityServoRecord& record) {
  check_record(record, 0);
  if (!(period_s > 0.0)) throw std::invalid_argument("period_s: must be > 0");
  if (!(model.M_s > 0.0) || !(model.D > 0.0)) throw std::invalid_argument("model: M_s and D must be > 0");
  const double a = std::exp(-model.D * period_s / model.M_s);
  const double b = (1.0 - a) / model.D;
  std::vector<double> out(record.qd_rad_s.size());
  out[0] = record.qd_rad_s[0];
  for (std::size_t k = 0; k < record.u_rad_s.size(); ++k) out[k + 1] = a * out[k] + b * record.u_rad_s[k];
  return out;
}

double prediction_rms(const VelocityServoModel& model, double period_s, const VelocityServoRecord& record) {
  const std::vector<double> p = predict_velocity(model, period_s, record);
  double ss = 0.0;
  for (std::size_t k = 1; k < p.size(); ++k) {
    const double e = p[k] - record.qd_rad_s[k];
    ss += e * e;
  }
  return p.size() > 1 ? std::sqrt(ss / static_cast<double>(p.size() - 1)) : 0.0;
}

}  // namespace optrack::engine
