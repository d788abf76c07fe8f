# optrack_sim: the Bullet world (double precision via bullet-float64). Bullet headers only here,
# and only in src/scene.cpp (the public headers are plain C++).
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
target_link_libraries(optrack_sim PUBLIC optrack_engine PRIVATE PkgConfig::BULLET)
optrack_target_defaults(optrack_sim)
