#pragma once
// A force/torque pair, the currency of force sensing (sensor model in sim/, identification
// controller in engine/).
#include <Eigen/Core>

namespace optrack::engine {

/// A wrench: force [N] and torque [N m] about a stated reference point, in a stated frame
/// (every use says which).
struct Wrench {
  Eigen::Vector3d force_N = Eigen::Vector3d::Zero();
  Eigen::Vector3d torque_N_m = Eigen::Vector3d::Zero();
};

}  // namespace optrack::engine
