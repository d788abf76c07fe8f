#pragma once
// The identification tool: JR3 sensor on the flange, and on it the probe — a stick with a
// thick bottom (paper §3).
//
// Geometry, all in the tool frame T (the robot description's tool frame; for the IRB140
// tool0: z out of the flange):
//
//          flange (z = 0)
//   ┌──────────┐  sensor: a disc, z in [0, sensor_thickness]; gauges at mid-thickness
//   └────┬─────┴────────────┐  arm: from the sensor axis along +x, length arm_length
//        :                  │  stick: along +z at x = arm_length (radius stick_radius),
//        :                  │         orthogonal to the sensor face
//        :                  │
//        :               ●══╪══════●  foot ("thick bottom"): a capsule along +x across the
//                                      stick's lower end, reaching under the bar
//
// The stick presses against the side of the bar (the normal force, in the path plane) and the
// foot up against its underside (the vertical force). The foot is a capsule across the bar, so
// its contact with the bar's underside is exact capsule-capsule geometry with a vertical
// normal wherever it crosses. The lever arm between the sensor axis and the stick is what
// makes the normal force produce a torque about the sensor z-axis when the tool is turned
// relative to the bar — the signal of the paper's reorientation loop (docs/method.md §4.2) —
// and why that rotation must be about the contact point, not the sensor axis.
//
// TCP: on the stick axis, at the height where a bar of nominal radius has its axis when the
// foot touches it; z along the stick, x along the arm. Masses are placeholders (jr3.json
// geometry_mass; the probe is aluminium/steel of the stated sizes).
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "optrack/engine/robot.hpp"

namespace optrack::sim {

struct ProbeGeometry {
  double sensor_diameter_m = 0.100;   ///< JR3 100M40A: 100 mm (model code)
  double sensor_thickness_m = 0.040;  ///< 40 mm (model code)
  double sensor_mass_kg = 0.55;       ///< placeholder (jr3.json placeholder_mass_kg)
  /// The part beyond the strain gauges, which the sensor "sees" (placeholder_tool_side_mass_kg).
  double sensor_tool_side_mass_kg = 0.25;
  double arm_length_m = 0.060;   ///< sensor axis to stick axis, along tool x
  double arm_mass_kg = 0.03;     ///< aluminium bar 60 x 15 x 10 mm
  double stick_radius_m = 0.004; ///< 8 mm steel rod
  double stick_length_m = 0.120; ///< sensor face to the foot's axis, along tool z
  double stick_mass_kg = 0.047;
  double foot_radius_m = 0.006;  ///< 12 mm: the "thick bottom"
  double foot_back_m = 0.010;    ///< foot extends this far behind the stick axis (-x)
  double foot_front_m = 0.040;   ///< ... and this far in front (+x, under the bar)
  double foot_mass_kg = 0.05;
  /// Sets only the TCP height (see above); the bar's real radius may differ.
  double nominal_bar_radius_m = 0.010;
};

/// A capsule in the tool frame: segment a-b, radius.
struct CapsuleSpec {
  Eigen::Vector3d a_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d b_m = Eigen::Vector3d::Zero();
  double radius_m = 0.0;
};

/// Everything the simulation and the controller need to know about the tool, derived from a
/// ProbeGeometry. Frames and mass properties are in the tool frame.
struct ProbeTool {
  ProbeGeometry geometry;
  engine::Payload total;      ///< all mass fixed to the flange (sensor + probe)
  engine::Payload tool_side;  ///< the mass the sensor carries (tool side of gauges + probe)
  Eigen::Isometry3d sensor_frame = Eigen::Isometry3d::Identity();  ///< tool <- sensor
  Eigen::Isometry3d tcp = Eigen::Isometry3d::Identity();           ///< tool <- TCP
  CapsuleSpec stick;  ///< collider, part 0
  CapsuleSpec foot;   ///< collider, part 1
};

/// Throws std::invalid_argument naming the offending field (non-positive sizes or masses,
/// tool-side mass above the sensor's).
ProbeTool make_probe_tool(const ProbeGeometry& geometry = {});

}  // namespace optrack::sim
