# vorloop::brain: the spiking cerebellum engine (spec sections 1-4, 6.4, 6.5) + brain_server main.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/plasticity/CMakeLists.txt)
  add_subdirectory(plasticity)  # vorloop_brain_plasticity (spec section 5)
endif()

add_library(vorloop_brain STATIC
  neurons.cpp
  network_spec.cpp
  plasticity_config.cpp
  network.cpp
  offline.cpp)
add_library(vorloop::brain ALIAS vorloop_brain)
target_include_directories(vorloop_brain PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(vorloop_brain PUBLIC vorloop::common PRIVATE vorloop::build_flags
                      nlohmann_json::nlohmann_json)
target_compile_features(vorloop_brain PUBLIC cxx_std_20)
# Lets GCC if-convert the clamps of ExpNonPositive so the membrane loop vectorises. It changes no
# arithmetic result (IEEE operations and rounding are unchanged; only FP-exception traps are ignored).
set_source_files_properties(neurons.cpp PROPERTIES COMPILE_OPTIONS -fno-trapping-math)
if(TARGET vorloop_brain_plasticity)
  target_link_libraries(vorloop_brain PUBLIC vorloop_brain_plasticity)
  target_compile_definitions(vorloop_brain PUBLIC VL_HAVE_PLASTICITY=1)
endif()
if(TARGET vorloop_tf)
  target_link_libraries(vorloop_brain PUBLIC vorloop_tf)
  target_compile_definitions(vorloop_brain PUBLIC VL_HAVE_TF=1)
endif()


# The brain side of the lockstep protocol (BrainService) and the serve mode over Fast DDS; shared
# by brain_server --serve and the orchestrator's in-process mode. Kept out of vorloop_brain so that
# the engine does not depend on DDS.
add_library(vorloop_brain_service STATIC brain_service.cpp serve.cpp)
add_library(vorloop::brain_service ALIAS vorloop_brain_service)
target_link_libraries(vorloop_brain_service PUBLIC vorloop::brain vorloop::msgs vorloop::transport
                      PRIVATE nlohmann_json::nlohmann_json vorloop::build_flags)

add_executable(brain_server main.cpp)
target_link_libraries(brain_server PRIVATE vorloop::brain vorloop::brain_service vorloop::build_flags)
