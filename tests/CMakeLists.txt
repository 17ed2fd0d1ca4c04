# Helper: one GoogleTest executable per room, its tests discovered by ctest.
# Tests get a bounded run time (TIMEOUT); benchmarks are not tests and carry the label "bench".
function(vl_add_gtest name)
  cmake_parse_arguments(ARG "" "TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 120)
  endif()
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main vorloop::build_flags)
  # gtest_discover_tests flattens a ";" list in PROPERTIES, so the labels are set by an include
  # file that runs after discovery.
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_LIST ${name}_TESTS
                       PROPERTIES TIMEOUT ${ARG_TIMEOUT})
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/${name}_labels.cmake
       "set_tests_properties(\${${name}_TESTS} PROPERTIES LABELS \"${ARG_LABELS}\")\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES
               ${CMAKE_CURRENT_BINARY_DIR}/${name}_labels.cmake)
endfunction()

if(VL_BUILD_TESTS)
  add_subdirectory(common)
endif()
foreach(room transfer_functions brain body orchestrator transport tools e2e faults fuzz)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${room}/CMakeLists.txt)
    add_subdirectory(${room})
  endif()
endforeach()
