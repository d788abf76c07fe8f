# optrack_api: the wire contract — JSON codecs, validation, problem+json. No httplib, no SQL.
# openapi.yaml (the source of truth) and the built-in robot descriptions from models/ are
# embedded at build time (one copy of the numbers: models/irb140.json).
optrack_embed_files(${CMAKE_CURRENT_BINARY_DIR}/api_embedded.cpp
  optrack::api::internal embedded_api_files
  ${CMAKE_CURRENT_SOURCE_DIR}/openapi.yaml)
# Built-in robots (api/src/robot_json.cpp builds them from these files at run time).
optrack_embed_files(${CMAKE_CURRENT_BINARY_DIR}/robot_models_embedded.cpp
  optrack::api::internal embedded_robot_models
  ${PROJECT_SOURCE_DIR}/models/irb140.json)
add_library(optrack_api
  src/problem_json.cpp
  src/problem_details.cpp
  src/path_json.cpp
  src/json_util.cpp
  src/robot_json.cpp
  src/solve_request.cpp
  src/profile_blob.cpp
  src/identification_json.cpp
  src/tracking_json.cpp
  src/robot_info.cpp
  src/servo_model_json.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/api_embedded.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/robot_models_embedded.cpp
)
target_include_directories(optrack_api PUBLIC include PRIVATE src ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(optrack_api PUBLIC optrack_engine optrack_sim nlohmann_json::nlohmann_json)
optrack_target_defaults(optrack_api)
