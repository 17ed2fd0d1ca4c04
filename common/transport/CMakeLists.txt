# vorloop::transport: RAII over Fast DDS 2.9, the lockstep protocol (StepServer, Barrier) and
# child-process launching. See docs/transport.md.
add_library(vorloop_transport STATIC
  barrier.cpp
  child_process.cpp
  cpu_placement.cpp
  dds.cpp
  security.cpp
  histogram.cpp
  lobby.cpp
  step_server.cpp
  server_process.cpp
  shm_cleanup.cpp
  transport_config.cpp)
add_library(vorloop::transport ALIAS vorloop_transport)
target_include_directories(vorloop_transport PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(vorloop_transport
  PUBLIC vorloop::msgs vorloop::common fastrtps fastcdr Threads::Threads
  PRIVATE vorloop::build_flags OpenSSL::Crypto)
target_compile_features(vorloop_transport PUBLIC cxx_std_20)
# The QoS profiles shipped with the sources (configs/dds/), for tools and tests.
target_compile_definitions(vorloop_transport PUBLIC
  VL_DDS_PROFILES_XML="${PROJECT_SOURCE_DIR}/configs/dds/vorloop_profiles.xml")
