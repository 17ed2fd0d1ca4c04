# vorloop::body: URDF -> Simbody plant with PID servos and sensors and its checkpoint encoding;
# vorloop::body_offline: the --offline driver; plus the thin body_server main.
find_package(tinyxml2 REQUIRED)  # the URDF pre-check (line numbers); urdfdom itself uses tinyxml

# Simbody 3.7's headers do not compile as C++20 with g++ 12 (ambiguous reversed operator== of
# SimTK index types), so the one TU that includes Simbody is built as C++17 behind a Simbody-free
# header (body_plant.h). vorloop::simbody adds -UNDEBUG (docs/build.md, "Simbody and NDEBUG").
add_library(vorloop_body_simbody OBJECT body_plant.cpp)
set_target_properties(vorloop_body_simbody PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
target_include_directories(vorloop_body_simbody PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(vorloop_body_simbody PRIVATE vorloop::simbody vorloop::build_flags yaml-cpp)

add_library(vorloop_body STATIC urdf_model.cpp body_config.cpp body_state_io.cpp
                                $<TARGET_OBJECTS:vorloop_body_simbody>)
add_library(vorloop::body ALIAS vorloop_body)
target_include_directories(vorloop_body PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_features(vorloop_body PUBLIC cxx_std_20)
target_link_libraries(vorloop_body
  PUBLIC vorloop::common
  PRIVATE vorloop::simbody urdfdom::urdfdom_model tinyxml2::tinyxml2 vorloop::build_flags)

# The offline driver of body_server (--offline: command CSV, --drive head-sine with the head twist
# of the TF library): tool code, linked only by the body_server executable and its tests, so that
# the engine does not depend on the transfer functions.
add_library(vorloop_body_offline STATIC offline.cpp)
add_library(vorloop::body_offline ALIAS vorloop_body_offline)
target_link_libraries(vorloop_body_offline PUBLIC vorloop::body PRIVATE vorloop::tf vorloop::build_flags)

# The body side of the lockstep protocol (BodyService) and the serve mode over Fast DDS; shared
# by body_server --serve and the orchestrator's in-process mode.
add_library(vorloop_body_service STATIC body_service.cpp serve.cpp)
add_library(vorloop::body_service ALIAS vorloop_body_service)
target_link_libraries(vorloop_body_service PUBLIC vorloop::body vorloop::msgs vorloop::transport
                      PRIVATE vorloop::build_flags)

add_executable(body_server main.cpp)
target_link_libraries(body_server PRIVATE vorloop::body vorloop::body_offline vorloop::body_service
                      vorloop::build_flags)
