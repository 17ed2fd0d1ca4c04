# Fault tests (issue 11): the real binaries under faults the tests create themselves.
add_test(NAME faults_full_disk
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/full_disk.sh ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}
                 ${PROJECT_SOURCE_DIR})
set_tests_properties(faults_full_disk PROPERTIES LABELS "e2e;faults" TIMEOUT 180 RESOURCE_LOCK e2e)
foreach(t progress run_dirs)
  add_test(NAME faults_${t}
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/${t}.sh ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}
                   ${PROJECT_SOURCE_DIR})
  set_tests_properties(faults_${t} PROPERTIES LABELS "e2e;faults" TIMEOUT 240 RESOURCE_LOCK e2e)
endforeach()
