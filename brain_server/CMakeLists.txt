# vorloop::brain: the spiking cerebellum engine (docs/model.md §1-4, 6.4, 6.5) + brain_server main.
add_subdirectory(plasticity)  # vorloop_brain_plasticity (docs/model.md §5)

add_library(vorloop_brain STATIC
  neurons.cpp
  network_spec.cpp
  plasticity_config.cpp
  network.cpp
  poisson_streams.cpp
  huge_pages.cpp)
add_library(vorloop::brain ALIAS vorloop_brain)
target_include_directories(vorloop_brain PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(vorloop_brain PUBLIC vorloop::common PRIVATE vorloop::build_flags
                      nlohmann_json::nlohmann_json)
target_compile_features(vorloop_brain PUBLIC cxx_std_20)
# Lets GCC if-convert the clamps of ExpNonPositive so the membrane loop vectorises. It changes no
# arithmetic result (IEEE operations and rounding are unchanged; only FP-exception traps are ignored).
set_source_files_properties(neurons.cpp PROPERTIES COMPILE_OPTIONS -fno-trapping-math)
target_link_libraries(vorloop_brain PUBLIC vorloop_brain_plasticity)

# The offline driver of brain_server (--offline: rates/spikes CSV, --drive open-loop-vor with the
# encoders of the TF library): tool code, linked only by the brain_server executable and its tests,
# so that the engine does not depend on the transfer functions.
add_library(vorloop_brain_offline STATIC offline.cpp)
add_library(vorloop::brain_offline ALIAS vorloop_brain_offline)
target_link_libraries(vorloop_brain_offline PUBLIC vorloop::brain
                      PRIVATE vorloop::tf nlohmann_json::nlohmann_json vorloop::build_flags)


# The brain side of the lockstep protocol (BrainService) and the serve mode over Fast DDS; shared
# by brain_server --serve and the orchestrator's in-process mode. Kept out of vorloop_brain so that
# the engine does not depend on DDS.
add_library(vorloop_brain_service STATIC brain_service.cpp serve.cpp)
add_library(vorloop::brain_service ALIAS vorloop_brain_service)
target_link_libraries(vorloop_brain_service PUBLIC vorloop::brain vorloop::msgs vorloop::transport
                      PRIVATE nlohmann_json::nlohmann_json vorloop::build_flags)

add_executable(brain_server main.cpp)
target_link_libraries(brain_server PRIVATE vorloop::brain vorloop::brain_offline vorloop::brain_service
                      vorloop::build_flags)
