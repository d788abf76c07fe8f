#include "optrack/sim/world.hpp"

#include <BulletDynamics/Featherstone/btMultiBodyConstraintSolver.h>
#include <BulletDynamics/Featherstone/btMultiBodyDynamicsWorld.h>
#include <btBulletDynamicsCommon.h>

namespace optrack::sim {

struct World::Impl {
  btDefaultCollisionConfiguration config;
  btCollisionDispatcher dispatcher{&config};
  btDbvtBroadphase broadphase;
  btMultiBodyConstraintSolver solver;
  btMultiBodyDynamicsWorld world{&dispatcher, &broadphase, &solver, &config};
};

World::World(WorldOptions options) : impl_(std::make_unique<Impl>()), options_(options) {
  impl_->world.setGravity(btVector3(options_.gravity.x(), options_.gravity.y(), options_.gravity.z()));
}

World::~World() = default;

void World::step() {
  // One fixed internal step per call: no sub-stepping, deterministic.
  impl_->world.stepSimulation(options_.step_s, 0, options_.step_s);
  time_s_ += options_.step_s;
}

}  // namespace optrack::sim
