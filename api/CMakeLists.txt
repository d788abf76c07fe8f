# optrack_api: the wire contract — JSON codecs, validation, problem+json. No httplib, no SQL.
# The built-in robot descriptions are embedded from models/ at build time (one copy of the
# numbers: models/irb140.json).
add_library(optrack_api
  src/problem_json.cpp
)
target_include_directories(optrack_api PUBLIC include PRIVATE src ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(optrack_api PUBLIC optrack_engine nlohmann_json::nlohmann_json)
optrack_target_defaults(optrack_api)
