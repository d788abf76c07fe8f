# optrack_sim: the Bullet world (double precision via bullet-float64). Bullet headers only here.
add_library(optrack_sim src/world.cpp)
target_include_directories(optrack_sim PUBLIC include PRIVATE src)
target_link_libraries(optrack_sim PUBLIC optrack_engine PRIVATE PkgConfig::BULLET)
optrack_target_defaults(optrack_sim)
