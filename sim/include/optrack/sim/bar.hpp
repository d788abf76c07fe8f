#pragma once
// The bar of the identification experiment (docs/formats.md §5.1): a tube of circular
// cross-section along a smoothed centre-line, in the robot base frame.
//
// The centre-line polyline is interpolated by a natural cubic spline in chord length (C^2),
// then resampled into a chain of segments; the simulated bar is the compound of one capsule
// per segment (capsule-capsule contact is exact, and the union of capsules is the tube swept
// by a sphere along the chain, so normals are smooth on the outside of bends and step by the
// segment's turning angle on the inside; docs/simulation.md §6). A new vertex is placed where
// the spline has turned by max_segment_turn_rad or after max_segment_m, so segments are
// short only where the bar is curved; the chain's sag from the spline, R dtheta^2 / 8, is
// 2 um at R = 0.2 m with the default 0.5 deg. The ground-truth figures are
// measured against this chain — the surface that was really simulated — except orientation,
// which uses the smoothed tangent (smooth_tangent_at).
#include <Eigen/Core>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace optrack::sim {

/// What an operator gives the robot, not knowledge of the bar (docs/formats.md §5.1).
struct BarApproach {
  Eigen::Vector3d start_m = Eigen::Vector3d::Zero();  ///< TCP start position, base frame [m]
  Eigen::Vector3d search_direction = Eigen::Vector3d::UnitX();  ///< direction to search for contact
  /// Optional extension of the format: roughly which way to slide once in contact (only its
  /// sign relative to the bar's tangent matters). Absent: the controller slides along
  /// up x (measured normal force), i.e. counter-clockwise seen from above around the bar.
  std::optional<Eigen::Vector3d> slide_direction;
};

struct BarSpec {
  std::string name = "bar";
  std::vector<Eigen::Vector3d> centerline_m;  ///< >= 2 distinct points, base frame [m]
  double radius_m = 0.01;                     ///< tube radius [m], > 0
  double friction = 0.2;  ///< Coulomb coefficient probe-bar [-] (dry steel 0.15-0.3, placeholder)
  std::optional<BarApproach> approach;
};

struct BarGeometryOptions {
  double max_segment_m = 0.005;             ///< capsule length bound [m]
  double max_segment_turn_rad = 0.5 * 3.14159265358979323846 / 180.0;  ///< 0.5 deg
};

/// Closest point of the simulated bar axis (the segment chain) to a query point.
struct BarClosest {
  double s_m = 0.0;                                    ///< arc length along the chain [m]
  Eigen::Vector3d point = Eigen::Vector3d::Zero();     ///< on the axis [m]
  Eigen::Vector3d tangent = Eigen::Vector3d::UnitX();  ///< unit, increasing s
  double distance_m = 0.0;                             ///< |query - point| [m]
};

class BarGeometry {
 public:
  /// Validates the spec (std::invalid_argument naming the field: fewer than 2 points,
  /// coincident consecutive points, non-finite values, radius <= 0, friction < 0).
  explicit BarGeometry(BarSpec spec, BarGeometryOptions options = {});

  const BarSpec& spec() const { return spec_; }
  double radius_m() const { return spec_.radius_m; }
  double friction() const { return spec_.friction; }
  double length_m() const { return s_.back(); }
  /// Vertices of the capsule chain (base frame) and their arc lengths.
  const std::vector<Eigen::Vector3d>& chain() const { return chain_; }
  const std::vector<double>& chain_s() const { return s_; }
  /// Smallest radius of curvature of the spline [m] (inf for a straight bar).
  double min_curvature_radius_m() const { return min_radius_m_; }
  /// Point and unit tangent at arc length s (clamped to [0, length]).
  Eigen::Vector3d point_at(double s_m) const;
  Eigen::Vector3d tangent_at(double s_m) const;
  /// Tangent of the smooth centre-line at s: the chain's segment directions blended
  /// linearly between vertex tangents (mean of the two segments meeting there), so it turns
  /// continuously instead of by a segment's angle at each joint. The reference for the
  /// orientation figure.
  Eigen::Vector3d smooth_tangent_at(double s_m) const;
  BarClosest closest(const Eigen::Vector3d& p) const;

 private:
  BarSpec spec_;
  std::vector<Eigen::Vector3d> chain_;
  std::vector<double> s_;
  double min_radius_m_ = 0.0;
};

/// The steepest rise of the bar's axis (its chain's segments) from the horizontal plane of the
/// robot base [rad], in [0, pi/2]: 0 for a bar in a horizontal plane.
double steepest_rise_rad(const BarGeometry& bar);

/// Names of the built-in bars ("paper", "straight", "s-curve", "arc").
std::vector<std::string> preset_bar_names();
/// A built-in bar by name (without the "preset:" prefix). Unknown names throw
/// std::invalid_argument listing the known ones.
///  - paper: a curved bar ~0.5 m long, bulging away from the robot, in the horizontal plane
///    z = 0.35 m in front of it (well inside reach, flange pointing down).
///  - straight: 0.3 m straight bar across the front of the robot.
///  - s-curve: ~0.45 m S-shaped bar (curvature changes sign), same plane.
///  - arc: a circular arc of radius 0.25 m about the base axis (the probe on its inside).
BarSpec preset_bar(std::string_view name);

/// The approach an operator would set up for this bar if none is given (docs/formats.md §5.1:
/// close to the bar's start, searching towards it): the TCP 1 mm along the bar from its first
/// centre-line point, on the robot's side, 8 mm from touching, with the top of the probe's
/// foot 2 mm below the bar's underside; search horizontally towards the bar; slide towards
/// the rest of the bar. Only the bar's first point, tangent and radius are used — what an
/// operator sees when placing the robot.
/// stick_radius_m: probe stick radius; tcp_above_foot_top_m: height of the TCP above the top
/// of the probe's foot (the nominal bar radius of ProbeGeometry).
BarApproach derived_approach(const BarGeometry& bar, double stick_radius_m, double tcp_above_foot_top_m);

}  // namespace optrack::sim
