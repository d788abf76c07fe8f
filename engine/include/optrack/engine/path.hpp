#pragma once
// Joint-space path q = f(s), s in [0, 1], fitted to joint samples by a C^4 quintic spline
// (interpolating, or smoothing for noisy measured paths). f, f', f'', f''' are analytic.
#include <Eigen/Core>
#include <vector>

namespace optrack::engine {

struct PathFitOptions {
  /// 0 = interpolating spline. > 0 = smoothing: penalty weight on roughness; samples are
  /// approximated in the least-squares sense (see path.cpp for the exact functional).
  double smoothing = 0.0;
};

/// Evaluated path point. All vectors have dof() entries.
struct PathPoint {
  Eigen::VectorXd q;    ///< f(s)      [rad]
  Eigen::VectorXd d1;   ///< f'(s)     [rad]
  Eigen::VectorXd d2;   ///< f''(s)    [rad]
  Eigen::VectorXd d3;   ///< f'''(s)   [rad]
  /// The sample interval of the last evaluate() into this point: where the next s lies in it
  /// or the one after (evaluation along s), the interval search is skipped. Any value is safe.
  int interval = -1;
};

class JointPath {
 public:
  /// An empty path (dof() == 0); fit() makes a usable one.
  JointPath() = default;
  /// samples: one row per sample, one column per joint (>= 4 rows). s: empty (uniform) or
  /// strictly increasing, same length as rows; it is rescaled to [0, 1].
  /// Throws std::invalid_argument naming the offending argument.
  static JointPath fit(const std::vector<double>& s, const Eigen::MatrixXd& samples,
                       const PathFitOptions& options = {});

  int dof() const;
  /// Evaluates f and its derivatives at s (clamped to [0, 1]); with derivatives = 2 the third
  /// is left as it was (the constraint rows and the limit check need f, f', f'' only), with
  /// position = false f itself (kinematic limits and position-independent models need f', f''
  /// only).
  void evaluate(double s, PathPoint& out, int derivatives = 3, bool position = true) const;
  PathPoint evaluate(double s) const;
  /// f' and f'' (and f where q is not null) at count values of s, in the order given, into
  /// arrays of count * dof() entries, point after point (d1[k * dof() + j]): each point's
  /// values are evaluate()'s to the bit (the same code), without its per-call checks.
  /// interval: as PathPoint::interval (updated; any value is safe). For the dense limit check,
  /// which evaluates the points of one profile interval together.
  void evaluate_many(const double* s, int count, double* q, double* d1, double* d2, int& interval) const;
  /// The (rescaled) sample abscissae the spline was fitted on.
  const std::vector<double>& knots() const { return knots_; }

 private:
  std::vector<double> knots_;            // breakpoints in [0, 1]
  // Piecewise polynomial coefficients in the power basis of (s - knots_[seg]), one
  // contiguous array so that evaluate() touches one cache-friendly block:
  // coeffs_[(seg * kRows + r) * dof_ + joint] multiplies (s - knots_[seg])^r, r = 0..5; rows
  // 6..10 hold 2 c2, 3 c3, 4 c4, 6 c3 and 12 c4, the derivatives' constant products, rounded
  // once as evaluate() would round them (the same values, so the same results to the bit).
  static constexpr int kOrder = 6;
  static constexpr int kRow2c2 = kOrder, kRow3c3 = kOrder + 1, kRow4c4 = kOrder + 2, kRow6c3 = kOrder + 3,
                       kRow12c4 = kOrder + 4;
  static constexpr int kRows = kOrder + 5;
  std::vector<double> coeffs_;
  int dof_ = 0;
};

}  // namespace optrack::engine
