# libFuzzer targets (OPTRACK_FUZZ=ON, clang; docs/testing.md). Each has its seed corpus in
# corpus/<target>/ and two CTest tests, label fuzz:
#   fuzz_<target>_seeds   every seed (and every saved reproducer) run once: a regression replay
#   fuzz_<target>         a bounded run (OPTRACK_FUZZ_SECONDS) growing a corpus in the build tree
set(OPTRACK_FUZZ_SECONDS 20 CACHE STRING "Seconds of each bounded fuzz run in CTest")

function(optrack_add_fuzzer name)
  cmake_parse_arguments(ARG "" "" "LIBS;ARGS" ${ARGN})
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARG_LIBS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  optrack_target_defaults(${name})
  set(seeds ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  set(work ${CMAKE_CURRENT_BINARY_DIR}/corpus/${name})
  file(MAKE_DIRECTORY ${work} ${CMAKE_CURRENT_BINARY_DIR}/artifacts)
  set(common -artifact_prefix=${CMAKE_CURRENT_BINARY_DIR}/artifacts/${name}- -timeout=10
             -rss_limit_mb=4096 -print_final_stats=1 ${ARG_ARGS})
  add_test(NAME fuzz_${name}_seeds COMMAND ${name} ${common} -runs=0 ${seeds})
  add_test(NAME fuzz_${name} COMMAND ${name} ${common} -max_total_time=${OPTRACK_FUZZ_SECONDS}
           ${work} ${seeds})
  set_tests_properties(fuzz_${name}_seeds fuzz_${name} PROPERTIES LABELS fuzz)
  set_tests_properties(fuzz_${name} PROPERTIES TIMEOUT 600 DEPENDS fuzz_${name}_seeds)
endfunction()

optrack_add_fuzzer(problem_json_fuzz LIBS optrack_api)
optrack_add_fuzzer(path_json_fuzz LIBS optrack_api)
optrack_add_fuzzer(path_csv_fuzz LIBS optrack_api)
optrack_add_fuzzer(robot_json_fuzz LIBS optrack_api)
optrack_add_fuzzer(tracking_json_fuzz LIBS optrack_api)
optrack_add_fuzzer(identification_json_fuzz LIBS optrack_api)
optrack_add_fuzzer(servo_model_json_fuzz LIBS optrack_api)
# The real server in-process (server/http, server/jobs, server/storage); the -max_len covers
# a request line, headers and a small body.
optrack_add_fuzzer(http_request_fuzz LIBS optrack_http optrack_jobs optrack_storage optrack_log
                   ARGS -max_len=8192)
target_include_directories(http_request_fuzz PRIVATE ${PROJECT_SOURCE_DIR}/server/log)
add_custom_target(optrack_fuzzers DEPENDS problem_json_fuzz path_json_fuzz path_csv_fuzz robot_json_fuzz
  tracking_json_fuzz identification_json_fuzz servo_model_json_fuzz http_request_fuzz)
