# optrack_egm: ABB's Externally Guided Motion over UDP (docs/egm.md). The message schema
# (proto/egm.proto) is compiled with Debian's protoc at build time; the generated code stays
# inside the liboptrack_egm_codec.so module (its public headers are plain C++). Depends on the engine only: no
# Bullet, no Ipopt.
find_package(Protobuf REQUIRED)

add_library(optrack_egm_proto STATIC)
protobuf_generate(TARGET optrack_egm_proto LANGUAGE cpp
  PROTOS ${CMAKE_CURRENT_SOURCE_DIR}/proto/egm.proto
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}/proto
  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_include_directories(optrack_egm_proto SYSTEM PUBLIC ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(optrack_egm_proto PUBLIC protobuf::libprotobuf-lite)  # optimize_for = LITE_RUNTIME
set_target_properties(optrack_egm_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_compile_features(optrack_egm_proto PUBLIC cxx_std_20)

# The protobuf encoding (src/protobuf_codec.cpp) is a module of its own, next to the
# executables, which the first EGM message loads (src/egm_codec.hpp): programs that link the
# EGM code do not load libprotobuf-lite at start-up (optrack --help, optrackd without a robot
# over EGM).
add_library(optrack_egm_codec MODULE src/protobuf_codec.cpp)
target_include_directories(optrack_egm_codec PRIVATE include src)
target_link_libraries(optrack_egm_codec PRIVATE optrack_egm_proto)
set_target_properties(optrack_egm_codec PROPERTIES PREFIX "lib" OUTPUT_NAME optrack_egm_codec
  LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
optrack_target_defaults(optrack_egm_codec)
add_dependencies(optrack_egm_codec optrack_egm_proto)  # egm.pb.h before our sources

add_library(optrack_egm
  src/messages.cpp
  src/udp_socket.cpp
  src/egm_link.cpp
  src/egm_robot_link.cpp
)
target_include_directories(optrack_egm PUBLIC include)
target_link_libraries(optrack_egm PUBLIC optrack_engine)
optrack_target_defaults(optrack_egm)
add_dependencies(optrack_egm optrack_egm_codec)

# The simulated robot as an EGM controller (tests, `optrack egm-peer`): the only part of
# egm/ that uses the simulation.
add_library(optrack_egm_peer peer/egm_peer.cpp)
target_include_directories(optrack_egm_peer PUBLIC peer)
target_link_libraries(optrack_egm_peer PUBLIC optrack_egm optrack_sim)
optrack_target_defaults(optrack_egm_peer)
