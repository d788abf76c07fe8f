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

# --- engine core (path, reachability): Google Benchmark; errors and allocations as counters ---
find_package(benchmark REQUIRED)
add_executable(engine_bench engine_bench.cpp)
target_link_libraries(engine_bench PRIVATE optrack_engine benchmark::benchmark
  nlohmann_json::nlohmann_json)
target_include_directories(engine_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/engine)
target_compile_definitions(engine_bench PRIVATE OPTRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
optrack_target_defaults(engine_bench)
if(OPTRACK_BUILD_TESTS)
  add_test(NAME bench_engine_smoke COMMAND engine_bench --benchmark_min_time=0.001)
  set_tests_properties(bench_engine_smoke PROPERTIES TIMEOUT 300)
endif()

# --- reachability per problem and grid, and the scaling run (250 ... 64 000 points) ---
add_executable(optrack_scaling_bench scaling_bench.cpp)
target_link_libraries(optrack_scaling_bench PRIVATE optrack_engine nlohmann_json::nlohmann_json)
target_include_directories(optrack_scaling_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/engine)
target_compile_definitions(optrack_scaling_bench PRIVATE OPTRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
optrack_target_defaults(optrack_scaling_bench)
# --- the seeded property test's large run (tests/engine/random_problems.hpp) ---
add_executable(optrack_property_bench property_bench.cpp)
target_link_libraries(optrack_property_bench PRIVATE optrack_engine)
target_include_directories(optrack_property_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/engine)
optrack_target_defaults(optrack_property_bench)
# --- what the dense limit check can miss, against one with 64 points per interval ---
add_executable(optrack_check_bench check_bench.cpp)
target_link_libraries(optrack_check_bench PRIVATE optrack_engine nlohmann_json::nlohmann_json)
target_include_directories(optrack_check_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/engine)
target_compile_definitions(optrack_check_bench PRIVATE OPTRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
optrack_target_defaults(optrack_check_bench)
if(OPTRACK_BUILD_TESTS)
  add_test(NAME bench_scaling_smoke COMMAND optrack_scaling_bench --quick)
  add_test(NAME bench_property_smoke COMMAND optrack_property_bench --trials 4)
  add_test(NAME bench_check_smoke COMMAND optrack_check_bench --trials 4)
  set_tests_properties(bench_scaling_smoke bench_property_smoke bench_check_smoke PROPERTIES TIMEOUT 300)
endif()

# --- PVC (engine/pvc, engine/tracking): step cost [us] and tracking real-time factor, IRB140 ---
add_executable(optrack_pvc_bench pvc_bench.cpp)
target_link_libraries(optrack_pvc_bench PRIVATE optrack_engine optrack_api nlohmann_json::nlohmann_json)
target_include_directories(optrack_pvc_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/engine)
target_compile_definitions(optrack_pvc_bench PRIVATE OPTRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
optrack_target_defaults(optrack_pvc_bench)
if(OPTRACK_BUILD_TESTS)
  add_test(NAME bench_pvc_smoke COMMAND optrack_pvc_bench --repeat 1)
  set_tests_properties(bench_pvc_smoke PROPERTIES TIMEOUT 300)
endif()

# --- the reference of bench/http_bench.sh: bare cpp-httplib serving a fixed body ---
add_executable(optrack_bare_httplib_server bare_httplib_server.cpp)
target_link_libraries(optrack_bare_httplib_server PRIVATE PkgConfig::HTTPLIB Threads::Threads)
optrack_target_defaults(optrack_bare_httplib_server)

# --- the reference of bench/startup_bench.sh: a small program linked to the same engine ---
add_executable(optrack_startup_reference startup_reference.cpp)
target_link_libraries(optrack_startup_reference PRIVATE optrack_engine)
optrack_target_defaults(optrack_startup_reference)
add_executable(optrack_startup_cxx_reference startup_cxx_reference.cpp)
target_link_libraries(optrack_startup_cxx_reference PRIVATE optrack_engine)
optrack_target_defaults(optrack_startup_cxx_reference)

# --- EGM timing: sessions over UDP against the real-time simulated controller (docs/egm.md §5) ---
add_executable(optrack_egm_bench egm_bench.cpp)
target_link_libraries(optrack_egm_bench PRIVATE optrack_egm_peer optrack_api Threads::Threads)
target_include_directories(optrack_egm_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/egm)
optrack_target_defaults(optrack_egm_bench)
if(OPTRACK_BUILD_TESTS)
  add_test(NAME bench_egm_smoke COMMAND optrack_egm_bench --sessions 1)
  set_tests_properties(bench_egm_smoke PROPERTIES TIMEOUT 300)
endif()

# --- one hash of every bit the limit check and the path's evaluation return (two builds compared) ---
add_executable(optrack_check_bits check_bits.cpp)
target_link_libraries(optrack_check_bits PRIVATE optrack_engine nlohmann_json::nlohmann_json)
target_include_directories(optrack_check_bits PRIVATE ${PROJECT_SOURCE_DIR}/tests/engine)
target_compile_definitions(optrack_check_bits PRIVATE OPTRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
optrack_target_defaults(optrack_check_bits)
if(OPTRACK_BUILD_TESTS)
  add_test(NAME bench_check_bits_smoke COMMAND optrack_check_bits --trials 2)
  set_tests_properties(bench_check_bits_smoke PROPERTIES TIMEOUT 300)
endif()
