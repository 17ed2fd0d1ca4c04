# tests/brain: the engine core (neurons, network, devices, config, CLI). The plasticity rules have
# their own suite in tests/brain/plasticity/.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/plasticity/CMakeLists.txt)
  add_subdirectory(plasticity)
endif()

if(VL_BUILD_TESTS)
  vl_add_gtest(brain_neurons_test SOURCES neurons_test.cpp LIBS vorloop::brain
               LABELS "unit;fast" TIMEOUT 120)
endif()

if(VL_BUILD_TESTS)
  vl_add_gtest(brain_network_test SOURCES network_test.cpp alloc_counter.cpp LIBS vorloop::brain
               LABELS "unit;fast" TIMEOUT 120)
  target_compile_definitions(brain_network_test PRIVATE VL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
