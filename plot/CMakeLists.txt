# optrack_plot: SVG figures of identification, optimisation and tracking results (our own
# chart code; docs/architecture.md §1). On engine, sim and api; no httplib, no SQL, no I/O.
add_library(optrack_plot
  src/chart.cpp
  src/figures.cpp)
target_include_directories(optrack_plot PUBLIC include)
target_link_libraries(optrack_plot PUBLIC optrack_api optrack_sim optrack_engine)
optrack_target_defaults(optrack_plot)
