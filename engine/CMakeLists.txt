# optrack_engine: pure math (Eigen, Ipopt). Ipopt headers only under solver/, and Ipopt itself
# only in the optrack_ipopt module.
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
  # the loader of the Ipopt and Bullet modules (docs/architecture.md §1)
  src/module_loader.cpp
  # robot model (rigid body, kinematics)
  src/robot.cpp
  # path velocity control, reference plant, tracking run (docs/method.md §5)
  src/pvc.cpp
  src/plant.cpp
  src/tracking.cpp
  # contact-force path identification controller (docs/method.md §4)
  src/identification.cpp
  # the velocity-reference joint model u = M qdd + D qd and its fit (docs/velocity-reference.md)
  src/servo_model.cpp
  # collocation (solver/, Ipopt)
  solver/radau_transcription.cpp
  solver/collocation.cpp
)
target_include_directories(optrack_engine PUBLIC include PRIVATE src)
target_link_libraries(optrack_engine PUBLIC Eigen3::Eigen ${CMAKE_DL_LIBS})
optrack_target_defaults(optrack_engine)

# Ipopt (and MUMPS, BLAS, LAPACK, gfortran, scotch: a dozen shared objects) in a module of its
# own, loaded by the collocation on its first solve (solver/ipopt_module.hpp): programs that
# never run one do not load them at start-up. Next to the executables, where it is looked for.
add_library(optrack_ipopt MODULE solver/ipopt_module.cpp)
target_include_directories(optrack_ipopt PRIVATE include src solver)
target_link_libraries(optrack_ipopt PRIVATE Eigen3::Eigen PkgConfig::IPOPT)
set_target_properties(optrack_ipopt PROPERTIES PREFIX "lib" OUTPUT_NAME optrack_ipopt
  LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
optrack_target_defaults(optrack_ipopt)
add_dependencies(optrack_engine optrack_ipopt)
