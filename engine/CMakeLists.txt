# optrack_engine: pure math (Eigen, Ipopt). Ipopt headers only under solver/.
add_library(optrack_engine
  src/problem.cpp
  src/torque_model.cpp
  # path / constraints / reachability / trajectory sampling (engine-core)
  src/path.cpp
  src/constraints.cpp
  src/nodal_reachability.cpp
  src/reachability.cpp
  src/speed_profile.cpp
  src/limit_check.cpp
  src/solve.cpp
  # robot model (rigid body, kinematics)
  src/robot.cpp
  # path velocity control, reference plant, tracking run (docs/method.md §5)
  src/pvc.cpp
  src/plant.cpp
  src/tracking.cpp
  # contact-force path identification controller (docs/method.md §4)
  src/identification.cpp
  # collocation (solver/, Ipopt)
  solver/radau_transcription.cpp
  solver/collocation.cpp
)
target_include_directories(optrack_engine PUBLIC include PRIVATE src)
target_link_libraries(optrack_engine PUBLIC Eigen3::Eigen PRIVATE PkgConfig::IPOPT)
optrack_target_defaults(optrack_engine)
