# optrack_engine: pure math (Eigen, Ipopt). Ipopt headers only under solver/.
add_library(optrack_engine
  src/problem.cpp
  src/torque_model.cpp
  # path / constraints / reachability / trajectory sampling (engine-core)
  # robot model (rigid body, kinematics)
  # collocation (solver/, Ipopt)
)
target_include_directories(optrack_engine PUBLIC include PRIVATE src)
target_link_libraries(optrack_engine PUBLIC Eigen3::Eigen PRIVATE PkgConfig::IPOPT)
optrack_target_defaults(optrack_engine)
