# bench

# --- collocation (engine/solver): R1, R2, weighted and viscous variants; prints a table ---
add_executable(optrack_collocation_bench collocation_bench.cpp)
target_link_libraries(optrack_collocation_bench PRIVATE optrack_engine nlohmann_json::nlohmann_json)
target_include_directories(optrack_collocation_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/engine)
target_compile_definitions(optrack_collocation_bench PRIVATE
  OPTRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
optrack_target_defaults(optrack_collocation_bench)
if(OPTRACK_BUILD_TESTS)
  # Smoke run (one repetition) so that the benchmark keeps building and working.
  add_test(NAME bench_collocation_smoke COMMAND optrack_collocation_bench --repeat 1)
  set_tests_properties(bench_collocation_smoke PROPERTIES TIMEOUT 300)
endif()
