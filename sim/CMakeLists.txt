# optrack_sim: the simulated cell (double precision Bullet via bullet-float64). Bullet headers
# only in src/bullet_world.cpp, and Bullet itself only in the optrack_bullet module, which a
# Scene loads when the first one is built (src/bullet_world.hpp): programs that never simulate
# do not load Bullet at start-up. The public headers are plain C++.
add_library(optrack_sim
  src/scene.cpp
  src/servo.cpp
  src/velocity_servo.cpp
  src/servo_identification.cpp
  src/jr3.cpp
  src/probe.cpp
  src/bar.cpp
  src/bullet_plant.cpp
  src/identification_run.cpp
  src/tracking_run.cpp
)
target_include_directories(optrack_sim PUBLIC include PRIVATE src)
target_link_libraries(optrack_sim PUBLIC optrack_engine)
optrack_target_defaults(optrack_sim)

# The Bullet world (src/bullet_world.*), next to the executables, where it is looked for.
add_library(optrack_bullet MODULE src/bullet_world.cpp)
target_include_directories(optrack_bullet PRIVATE include src)
target_link_libraries(optrack_bullet PRIVATE PkgConfig::BULLET Eigen3::Eigen)
# (the public headers it includes name engine types; it uses none of their functions)
target_include_directories(optrack_bullet PRIVATE ${PROJECT_SOURCE_DIR}/engine/include)
set_target_properties(optrack_bullet PROPERTIES PREFIX "lib" OUTPUT_NAME optrack_bullet
  LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
optrack_target_defaults(optrack_bullet)
add_dependencies(optrack_sim optrack_bullet)
