#include "optrack/sim/probe.hpp"

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace optrack::sim {

namespace {

struct Body {
  double m;
  Eigen::Vector3d c;
  Eigen::Matrix3d i;  // about c, tool axes
};

// Solid cylinder of radius r, length l, axis along unit `axis`, centred at c.
Body cylinder(double m, double r, double l, const Eigen::Vector3d& axis, const Eigen::Vector3d& c) {
  const double ia = 0.5 * m * r * r;
  const double it = m * (3.0 * r * r + l * l) / 12.0;
  const Eigen::Matrix3d aa = axis * axis.transpose();
  return {m, c, ia * aa + it * (Eigen::Matrix3d::Identity() - aa)};
}

Body box(double m, const Eigen::Vector3d& size, const Eigen::Vector3d& c) {
  const Eigen::Vector3d s2 = size.cwiseProduct(size);
  Eigen::Matrix3d i = Eigen::Matrix3d::Zero();
  i(0, 0) = m * (s2.y() + s2.z()) / 12.0;
  i(1, 1) = m * (s2.x() + s2.z()) / 12.0;
  i(2, 2) = m * (s2.x() + s2.y()) / 12.0;
  return {m, c, i};
}

// Combination about the common centre of mass (parallel-axis theorem).
engine::Payload combine(const std::vector<Body>& bodies) {
  double m = 0.0;
  Eigen::Vector3d mc = Eigen::Vector3d::Zero();
  for (const Body& b : bodies) {
    m += b.m;
    mc += b.m * b.c;
  }
  engine::Payload p;
  p.mass_kg = m;
  p.com_m = mc / m;
  p.inertia_kg_m2.setZero();
  for (const Body& b : bodies) {
    const Eigen::Vector3d d = b.c - p.com_m;
    p.inertia_kg_m2 += b.i + b.m * (d.squaredNorm() * Eigen::Matrix3d::Identity() - d * d.transpose());
  }
  p.inertia_kg_m2 = 0.5 * (p.inertia_kg_m2 + p.inertia_kg_m2.transpose()).eval();
  return p;
}

}  // namespace

ProbeTool make_probe_tool(const ProbeGeometry& g) {
  const auto positive = [](double v, const char* name) {
    if (!(v > 0.0) || !std::isfinite(v)) {
      throw std::invalid_argument(std::string("ProbeGeometry.") + name + ": must be > 0");
    }
  };
  positive(g.sensor_diameter_m, "sensor_diameter_m");
  positive(g.sensor_thickness_m, "sensor_thickness_m");
  positive(g.sensor_mass_kg, "sensor_mass_kg");
  positive(g.sensor_tool_side_mass_kg, "sensor_tool_side_mass_kg");
  positive(g.arm_length_m, "arm_length_m");
  positive(g.arm_mass_kg, "arm_mass_kg");
  positive(g.stick_radius_m, "stick_radius_m");
  positive(g.stick_length_m, "stick_length_m");
  positive(g.stick_mass_kg, "stick_mass_kg");
  positive(g.foot_radius_m, "foot_radius_m");
  positive(g.foot_back_m, "foot_back_m");
  positive(g.foot_front_m, "foot_front_m");
  positive(g.foot_mass_kg, "foot_mass_kg");
  positive(g.nominal_bar_radius_m, "nominal_bar_radius_m");
  if (g.sensor_tool_side_mass_kg >= g.sensor_mass_kg) {
    throw std::invalid_argument("ProbeGeometry.sensor_tool_side_mass_kg: must be < sensor_mass_kg");
  }
  if (g.foot_radius_m <= g.stick_radius_m) {
    throw std::invalid_argument("ProbeGeometry.foot_radius_m: the bottom must be thicker than the stick");
  }
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX();
  const Eigen::Vector3d z = Eigen::Vector3d::UnitZ();
  const double h = g.sensor_thickness_m;
  const double r = 0.5 * g.sensor_diameter_m;
  const double l = g.arm_length_m;
  const double z_foot = h + g.stick_length_m;

  ProbeTool t;
  t.geometry = g;
  // Sensor: two discs either side of the gauges at mid-thickness.
  const Body robot_half = cylinder(g.sensor_mass_kg - g.sensor_tool_side_mass_kg, r, 0.5 * h, z, 0.25 * h * z);
  const Body tool_half = cylinder(g.sensor_tool_side_mass_kg, r, 0.5 * h, z, 0.75 * h * z);
  const double arm_thickness = 0.010;
  const Body arm = box(g.arm_mass_kg, Eigen::Vector3d(l, 0.015, arm_thickness),
                       Eigen::Vector3d(0.5 * l, 0.0, h + 0.5 * arm_thickness));
  const Body stick = cylinder(g.stick_mass_kg, g.stick_radius_m, g.stick_length_m, z,
                              Eigen::Vector3d(l, 0.0, h + 0.5 * g.stick_length_m));
  const double foot_len = g.foot_back_m + g.foot_front_m;
  const Body foot = cylinder(g.foot_mass_kg, g.foot_radius_m, foot_len, x,
                             Eigen::Vector3d(l + 0.5 * (g.foot_front_m - g.foot_back_m), 0.0, z_foot));
  t.total = combine({robot_half, tool_half, arm, stick, foot});
  t.tool_side = combine({tool_half, arm, stick, foot});

  t.sensor_frame = Eigen::Isometry3d::Identity();
  t.sensor_frame.translation() = 0.5 * h * z;  // gauges at mid-thickness (placeholder)
  t.tcp = Eigen::Isometry3d::Identity();
  t.tcp.translation() = Eigen::Vector3d(l, 0.0, z_foot - g.foot_radius_m - g.nominal_bar_radius_m);

  t.stick.a_m = Eigen::Vector3d(l, 0.0, h + g.stick_radius_m);
  t.stick.b_m = Eigen::Vector3d(l, 0.0, z_foot);
  t.stick.radius_m = g.stick_radius_m;
  t.foot.a_m = Eigen::Vector3d(l - g.foot_back_m, 0.0, z_foot);
  t.foot.b_m = Eigen::Vector3d(l + g.foot_front_m, 0.0, z_foot);
  t.foot.radius_m = g.foot_radius_m;
  return t;
}

}  // namespace optrack::sim
