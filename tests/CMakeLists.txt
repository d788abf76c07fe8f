find_package(GTest REQUIRED)
include(GoogleTest)

# optrack_add_test(NAME SOURCES... LIBS ...): one GoogleTest executable, tests discovered
# into CTest. Data paths are passed as compile definitions, never guessed at run time.
function(optrack_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    OPTRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    OPTRACK_BINARY_DIR="${PROJECT_BINARY_DIR}")
  optrack_target_defaults(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

# --- engine ---
optrack_add_test(engine_torque_model_test SOURCES engine/torque_model_test.cpp LIBS optrack_engine)
