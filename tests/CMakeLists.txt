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
optrack_add_test(engine_path_test SOURCES engine/path_test.cpp LIBS optrack_engine)
optrack_add_test(engine_constraints_test SOURCES engine/constraints_test.cpp LIBS optrack_engine)
optrack_add_test(engine_reachability_test SOURCES engine/reachability_test.cpp
  LIBS optrack_engine nlohmann_json::nlohmann_json)
# The refinement's reuse of the round before is compared with a full re-solve (engine/src).
target_include_directories(engine_reachability_test PRIVATE ${PROJECT_SOURCE_DIR}/engine/src)
optrack_add_test(engine_solve_test SOURCES engine/solve_test.cpp
  LIBS optrack_engine nlohmann_json::nlohmann_json)
# One case table against every solver (typed tests): exact times and the served limits.
optrack_add_test(engine_solver_cases_test SOURCES engine/solver_cases_test.cpp
  LIBS optrack_engine nlohmann_json::nlohmann_json)
# The seeded property test has its own main: `engine_property_test --trials=N`.
add_executable(engine_property_test engine/property_test.cpp)
target_link_libraries(engine_property_test PRIVATE optrack_engine GTest::gtest)
optrack_target_defaults(engine_property_test)
gtest_discover_tests(engine_property_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
optrack_add_test(engine_robot_test SOURCES engine/robot_test.cpp LIBS optrack_engine)
optrack_add_test(engine_identification_controller_test SOURCES engine/identification_controller_test.cpp
  LIBS optrack_engine optrack_api)
optrack_add_test(engine_pvc_test SOURCES engine/pvc_test.cpp LIBS optrack_engine)
optrack_add_test(engine_servo_model_test SOURCES engine/servo_model_test.cpp LIBS optrack_engine)
optrack_add_test(engine_collocation_test SOURCES engine/collocation_test.cpp
  LIBS optrack_engine nlohmann_json::nlohmann_json Threads::Threads)
# The transcription's exact derivatives are checked directly (engine/solver is private).
target_include_directories(engine_collocation_test PRIVATE ${PROJECT_SOURCE_DIR}/engine/solver)

# --- sim (Bullet IRB140, JR3, identification; issue 5) ---
optrack_add_test(sim_scene_test SOURCES sim/scene_test.cpp LIBS optrack_sim optrack_api)
optrack_add_test(sim_jr3_test SOURCES sim/jr3_test.cpp LIBS optrack_sim optrack_api)
optrack_add_test(sim_identification_run_test SOURCES sim/identification_run_test.cpp LIBS optrack_sim optrack_api)
optrack_add_test(sim_tracking_run_test SOURCES sim/tracking_run_test.cpp LIBS optrack_sim optrack_api)
optrack_add_test(sim_identified_path_tracking_test SOURCES sim/identified_path_tracking_test.cpp LIBS optrack_sim optrack_api)
# the velocity-reference servo and the identification of u = M qdd + D qd (issue P12 item 1)
optrack_add_test(sim_velocity_servo_test SOURCES sim/velocity_servo_test.cpp LIBS optrack_sim optrack_api)

# --- api ---
optrack_add_test(api_robot_json_test SOURCES api/robot_json_test.cpp LIBS optrack_api)
optrack_add_test(api_trajectory_stream_test SOURCES api/trajectory_stream_test.cpp LIBS optrack_api)
optrack_add_test(api_profile_blob_test SOURCES api/profile_blob_test.cpp LIBS optrack_api)
optrack_add_test(api_identification_json_test SOURCES api/identification_json_test.cpp LIBS optrack_api)
optrack_add_test(api_served_robot_test SOURCES api/served_robot_test.cpp LIBS optrack_api)
optrack_add_test(api_servo_model_json_test SOURCES api/servo_model_json_test.cpp LIBS optrack_api)
target_include_directories(api_served_robot_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/engine)

# --- plot (SVG figures, issue P11) ---
optrack_add_test(plot_chart_test SOURCES plot/chart_test.cpp LIBS optrack_plot)
optrack_add_test(plot_figures_test SOURCES plot/figures_test.cpp LIBS optrack_plot)

# --- layering and contract ---
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME layering_include_rules
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/tools/check_layering.py ${PROJECT_SOURCE_DIR})
add_test(NAME openapi_document_valid
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/tools/validate_openapi.py
          ${PROJECT_SOURCE_DIR}/api/openapi.yaml)

# --- server ---
# Tests that talk to the real optrackd get its path; httplib's client needs its .pc flags.
function(optrack_add_server_test name)
  optrack_add_test(${name} ${ARGN})
  target_compile_definitions(${name} PRIVATE OPTRACKD_PATH="$<TARGET_FILE:optrackd>"
    OPTRACK_CLI_PATH="$<TARGET_FILE:optrack>")
  target_link_libraries(${name} PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
  add_dependencies(${name} optrackd optrack optrack-solver)
endfunction()
optrack_add_server_test(server_http_basics_test SOURCES server/http_basics_test.cpp)
optrack_add_server_test(server_growing_pool_test SOURCES server/growing_pool_test.cpp LIBS optrack_http)
optrack_add_test(server_job_json_test SOURCES server/job_json_test.cpp LIBS optrack_http PkgConfig::HTTPLIB)
optrack_add_test(server_json_body_test SOURCES server/json_body_test.cpp LIBS optrack_http PkgConfig::HTTPLIB)
# Storage and queue tests run on both backends; PostgreSQL is a real server each test binary
# starts (common/postgres_server.cpp: initdb + postgres from Debian's postgresql, loopback).
set(OPTRACK_PG_TEST_SOURCES common/postgres_server.cpp)
optrack_add_server_test(server_migrations_test SOURCES server/migrations_test.cpp ${OPTRACK_PG_TEST_SOURCES}
  LIBS optrack_storage PkgConfig::LIBPQ)
optrack_add_test(server_group_commit_test SOURCES server/group_commit_test.cpp ${OPTRACK_PG_TEST_SOURCES}
  LIBS optrack_storage PkgConfig::LIBPQ)
optrack_add_test(server_repositories_test SOURCES server/repositories_test.cpp ${OPTRACK_PG_TEST_SOURCES}
  LIBS optrack_storage PkgConfig::LIBPQ)
optrack_add_server_test(server_api_test SOURCES server/api_test.cpp ${OPTRACK_PG_TEST_SOURCES}
  LIBS optrack_storage PkgConfig::LIBPQ)
optrack_add_server_test(server_durability_test SOURCES server/durability_test.cpp LIBS optrack_storage)
optrack_add_test(server_job_queue_test SOURCES server/job_queue_test.cpp ${OPTRACK_PG_TEST_SOURCES}
  LIBS optrack_jobs optrack_storage PkgConfig::LIBPQ)
# The README's curl blocks, run as they stand against a fresh server (tests/e2e/readme_blocks.py).
foreach(block quickstart pipeline)
  add_test(NAME e2e_readme_${block}
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/readme_blocks.py $<TARGET_FILE:optrackd>
            $<TARGET_FILE:optrack> ${PROJECT_SOURCE_DIR} ${block})
  set_tests_properties(e2e_readme_${block} PROPERTIES TIMEOUT 300)
endforeach()
# docs/api.md's curl examples, run in order against a fresh server (tests/e2e/api_doc_blocks.py).
add_test(NAME e2e_api_doc_examples
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/api_doc_blocks.py $<TARGET_FILE:optrackd>
          ${PROJECT_SOURCE_DIR})
set_tests_properties(e2e_api_doc_examples PROPERTIES TIMEOUT 450)
# Slow, idle and greedy clients: request deadline, per-client cap, probes answered meanwhile.
add_test(NAME e2e_slow_clients
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/slow_clients.py $<TARGET_FILE:optrackd>)
set_tests_properties(e2e_slow_clients PROPERTIES TIMEOUT 120)
# Bad input: a table of malformed requests over every route, each answered 4xx problem+json with
# its stable code, the server up and the database unchanged (tests/e2e/malformed_battery.py).
add_test(NAME e2e_malformed_battery
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/malformed_battery.py $<TARGET_FILE:optrackd>)
set_tests_properties(e2e_malformed_battery PROPERTIES TIMEOUT 180)
# kill -9 during every job kind and SSE stream, on one database (bench/kill9.py; the bench runs
# more cycles): every accepted job ends once, robot sessions never re-run, integrity ok.
add_test(NAME e2e_kill9_cycles
  COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/bench/kill9.py $<TARGET_FILE:optrackd> --cycles 3)
set_tests_properties(e2e_kill9_cycles PROPERTIES TIMEOUT 300)
# Three optrackd on one PostgreSQL (a real, temporary server), one killed -9 midway and
# restarted: every job ends succeeded once, one result row of its last attempt (bench/multinode_kill9.py;
# the bench runs more cycles and jobs).
add_test(NAME e2e_multinode_kill9
  COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/bench/multinode_kill9.py $<TARGET_FILE:optrackd>
          --cycles 1 --jobs 600)
set_tests_properties(e2e_multinode_kill9 PROPERTIES TIMEOUT 300)
# Two optrackd on one PostgreSQL, one owning the robot: any node answers (events, status,
# downloads), sessions POSTed on the other run on the owner, :stop and the e-stop reach it, the
# latch holds across the owner's restart, the owner's loss (tests/e2e/multinode_robot.py).
add_test(NAME e2e_multinode_robot
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/multinode_robot.py $<TARGET_FILE:optrackd>)
set_tests_properties(e2e_multinode_robot PROPERTIES TIMEOUT 240)
# kill -9 under 8 concurrent submitters (group commits): no job answered 202 is lost.
add_test(NAME e2e_kill9_burst
  COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/bench/kill9_burst.py $<TARGET_FILE:optrackd> --cycles 2)
set_tests_properties(e2e_kill9_burst PROPERTIES TIMEOUT 120)
# What `optrack optimise` serves, checked from the trajectory CSV the way a user would
# (tests/tools/check_trajectory.py: R1, R2, R2 + friction, the IRB140, a user arm).
add_test(NAME served_trajectory_limits
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/tools/check_trajectory.py
          $<TARGET_FILE:optrack> ${PROJECT_SOURCE_DIR})
set_tests_properties(served_trajectory_limits PROPERTIES TIMEOUT 600)
add_test(NAME cli_help
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/e2e/cli_help.sh $<TARGET_FILE:optrack>
          $<TARGET_FILE:optrack-solver> $<TARGET_FILE:optrackd>)
# `optrack identify-servo` writes the velocity-reference model file (issue P12 item 1).
add_test(NAME cli_identify_servo
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/e2e/cli_identify_servo.sh $<TARGET_FILE:optrack> ${Python3_EXECUTABLE})
set_tests_properties(cli_identify_servo PROPERTIES TIMEOUT 300)
# `optrack pipeline --control velocity-reference --json` (issue P12 items 3-4).
add_test(NAME cli_pipeline_velocity_reference
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/e2e/cli_pipeline_velocity.sh $<TARGET_FILE:optrack> ${Python3_EXECUTABLE})
set_tests_properties(cli_pipeline_velocity_reference PROPERTIES TIMEOUT 300)
# Ipopt and Bullet only in their modules, loaded on first use (docs/architecture.md §1).
# track --egm against egm-peer: two processes over UDP on 127.0.0.1 (issue 18, docs/egm.md)
add_test(NAME cli_egm
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/e2e/cli_egm.sh $<TARGET_FILE:optrack> ${Python3_EXECUTABLE})
set_tests_properties(cli_egm PROPERTIES TIMEOUT 300)
add_test(NAME cli_no_heavy_libraries
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/tools/check_needed.py
          $<TARGET_FILE_DIR:optrack> optrack optrackd optrack-solver)
# The figures `optrack optimise --plot-dir` and `optrack pipeline --out` write (issue P11).
add_test(NAME cli_plots
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/e2e/cli_plots.sh $<TARGET_FILE:optrack> ${PROJECT_SOURCE_DIR})
set_tests_properties(cli_plots PROPERTIES TIMEOUT 300)
add_test(NAME openapi_responses_match
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/tools/check_responses.py
          $<TARGET_FILE:optrackd> ${PROJECT_SOURCE_DIR}/api/openapi.yaml)
optrack_add_server_test(server_config_test SOURCES server/config_test.cpp LIBS optrack_app)
optrack_add_server_test(server_robot_api_test SOURCES server/robot_api_test.cpp)
optrack_add_server_test(server_robot_safety_test SOURCES server/robot_safety_test.cpp)
# The e-stop's latch with the database locked, across kill -9 and a SIGTERM drain (outside check
# oc13): a real SQLite file, a second connection holding its write lock.
optrack_add_server_test(server_estop_durability_test SOURCES server/estop_durability_test.cpp ${OPTRACK_PG_TEST_SOURCES}
  LIBS SQLite::SQLite3 PkgConfig::LIBPQ)
# optrackd with robot_egm_* against the simulated controller on loopback (issue 18, docs/egm.md §9).
optrack_add_server_test(server_robot_egm_test SOURCES server/robot_egm_test.cpp LIBS optrack_egm_peer optrack_api
  Threads::Threads)
# The SVG plot routes (issue P11): figures, their errors and links, over real HTTP.
optrack_add_server_test(server_plot_api_test SOURCES server/plot_api_test.cpp)
# --- server log (issue P6): the logger on its own, and optrackd's log over real HTTP ---
optrack_add_test(server_log_test SOURCES server/log_test.cpp LIBS optrack_log nlohmann_json::nlohmann_json)
optrack_add_server_test(server_logging_test SOURCES server/logging_test.cpp)

# --- the contract (issue P10): api/openapi.yaml against the running server and its clients ---
set(CONTRACT ${CMAKE_CURRENT_SOURCE_DIR}/contract)
# The server's route table (optrack_http_route_info in /metrics) is the document's operations.
add_test(NAME contract_route_table
  COMMAND ${Python3_EXECUTABLE} ${CONTRACT}/route_table.py $<TARGET_FILE:optrackd> ${PROJECT_SOURCE_DIR}/api/openapi.yaml)
# The proxy's checker finds each way of breaking the contract (a checker that finds nothing
# would pass everything).
add_test(NAME contract_checker_finds_mismatches
  COMMAND ${Python3_EXECUTABLE} ${CONTRACT}/checker_test.py ${PROJECT_SOURCE_DIR}/api/openapi.yaml)
# The API and end-to-end tests once more, every optrackd they start behind the validating proxy
# (tests/contract/validating_optrackd.py): each exchange checked against the document, any
# mismatch fails the test (tests/contract/run_validated.py).
foreach(t server_api_test server_robot_api_test server_robot_safety_test server_plot_api_test server_robot_egm_test)
  add_test(NAME contract_exchanges_${t}
    COMMAND ${Python3_EXECUTABLE} ${CONTRACT}/run_validated.py $<TARGET_FILE:optrackd>
            ${CMAKE_CURRENT_BINARY_DIR}/contract/${t} -- $<TARGET_FILE:${t}>)
  set_tests_properties(contract_exchanges_${t} PROPERTIES TIMEOUT 600)
endforeach()
foreach(block quickstart pipeline)
  add_test(NAME contract_exchanges_readme_${block}
    COMMAND ${Python3_EXECUTABLE} ${CONTRACT}/run_validated.py $<TARGET_FILE:optrackd>
            ${CMAKE_CURRENT_BINARY_DIR}/contract/readme_${block} --
            ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/readme_blocks.py {optrackd}
            $<TARGET_FILE:optrack> ${PROJECT_SOURCE_DIR} ${block})
  set_tests_properties(contract_exchanges_readme_${block} PROPERTIES TIMEOUT 300)
endforeach()
# The malformed battery's cases of meaning (not of framing: those are the proxy's to parse).
add_test(NAME contract_exchanges_malformed_battery
  COMMAND ${Python3_EXECUTABLE} ${CONTRACT}/run_validated.py $<TARGET_FILE:optrackd>
          ${CMAKE_CURRENT_BINARY_DIR}/contract/malformed_battery --
          ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/malformed_battery.py {optrackd})
set_tests_properties(contract_exchanges_malformed_battery PROPERTIES TIMEOUT 300)
add_test(NAME contract_exchanges_check_responses
  COMMAND ${Python3_EXECUTABLE} ${CONTRACT}/run_validated.py $<TARGET_FILE:optrackd>
          ${CMAKE_CURRENT_BINARY_DIR}/contract/check_responses --
          ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/tools/check_responses.py {optrackd}
          ${PROJECT_SOURCE_DIR}/api/openapi.yaml)
# Node tools from npm, pinned by tests/contract/package-lock.json and installed by the
# contract_node fixture (tests/contract/setup.sh: npm ci) before the tests that use them.
find_program(NODE_EXECUTABLE node REQUIRED)
find_program(BASH_EXECUTABLE bash REQUIRED)
add_test(NAME contract_node_setup COMMAND ${BASH_EXECUTABLE} ${CONTRACT}/setup.sh)
set_tests_properties(contract_node_setup PROPERTIES FIXTURES_SETUP contract_node TIMEOUT 600)
add_test(NAME contract_redocly_lint COMMAND ${BASH_EXECUTABLE} ${CONTRACT}/lint.sh)
set_tests_properties(contract_redocly_lint PROPERTIES FIXTURES_REQUIRED contract_node)
add_test(NAME contract_clients_compile
  COMMAND ${BASH_EXECUTABLE} ${CONTRACT}/clients.sh ${CMAKE_CURRENT_BINARY_DIR}/contract/clients)
set_tests_properties(contract_clients_compile PROPERTIES FIXTURES_REQUIRED contract_node
  FIXTURES_SETUP contract_clients TIMEOUT 300)
# identify → optimise → track → log through the generated client, against a real optrackd.
add_test(NAME contract_client_pipeline
  COMMAND ${NODE_EXECUTABLE} ${CMAKE_CURRENT_BINARY_DIR}/contract/clients/dist/pipeline.mjs $<TARGET_FILE:optrackd>)
set_tests_properties(contract_client_pipeline PROPERTIES FIXTURES_REQUIRED contract_clients TIMEOUT 300)

# --- the dashboard (issue P11) in Debian's headless Chromium, driven by playwright-core
# (pinned by tests/browser/package-lock.json), against a real optrackd ---
add_test(NAME browser_node_setup COMMAND ${BASH_EXECUTABLE} ${CONTRACT}/setup.sh ${CMAKE_CURRENT_SOURCE_DIR}/browser)
set_tests_properties(browser_node_setup PROPERTIES FIXTURES_SETUP browser_node TIMEOUT 600)
add_test(NAME browser_dashboard
  COMMAND ${NODE_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/browser/dashboard.mjs $<TARGET_FILE:optrackd>
          ${CMAKE_CURRENT_BINARY_DIR}/browser/screenshots)
set_tests_properties(browser_dashboard PROPERTIES FIXTURES_REQUIRED browser_node TIMEOUT 300)

# --- egm (ABB Externally Guided Motion over UDP on 127.0.0.1; issue 18) ---
optrack_add_test(egm_protocol_test SOURCES egm/egm_protocol_test.cpp LIBS optrack_egm)
optrack_add_test(egm_tracking_test SOURCES egm/egm_tracking_test.cpp LIBS optrack_egm_peer optrack_api
  Threads::Threads)
# Identification with the force through the protocol, and identify -> optimise -> track over EGM.
optrack_add_test(egm_identification_test SOURCES egm/egm_identification_test.cpp LIBS optrack_egm_peer optrack_api
  Threads::Threads)
