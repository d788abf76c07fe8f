#pragma once
// The simulated world: a double-precision Bullet multibody world at a fixed step.
// (The IRB140, the JR3 sensor, the probe and the bar are built into it; see notes/bullet.md.)
#include <Eigen/Core>
#include <memory>

namespace optrack::sim {

struct WorldOptions {
  double step_s = 0.001;                           ///< fixed physics step [s]
  Eigen::Vector3d gravity{0.0, 0.0, -9.81};        ///< [m/s^2]
};

class World {
 public:
  explicit World(WorldOptions options);
  ~World();
  World(const World&) = delete;
  World& operator=(const World&) = delete;
  /// Advances the world by one fixed step.
  void step();
  double time_s() const { return time_s_; }
  const WorldOptions& options() const { return options_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  WorldOptions options_;
  double time_s_ = 0.0;
};

}  // namespace optrack::sim
