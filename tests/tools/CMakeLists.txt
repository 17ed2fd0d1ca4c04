# tools/plot_run.py end to end on synthetic run directories (python3 + numpy + matplotlib).
# The interpreter must see Debian's python3-matplotlib: prefer /usr/bin/python3, since a python3
# earlier in PATH (pyenv, venv) may not. If none can import it, the test still runs and fails with
# the tool's "needs numpy and matplotlib" message rather than being silently skipped.
if(NOT VL_BUILD_TESTS)
  return()
endif()

set(vl_plot_python "")
find_program(vl_python_path NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
find_program(vl_python_any NAMES python3)
foreach(candidate ${vl_python_path} ${vl_python_any})
  if(NOT vl_plot_python AND candidate)
    execute_process(COMMAND ${candidate} -c "import numpy, matplotlib"
                    RESULT_VARIABLE vl_import_result OUTPUT_QUIET ERROR_QUIET)
    if(vl_import_result EQUAL 0)
      set(vl_plot_python ${candidate})
    endif()
  endif()
endforeach()
if(NOT vl_plot_python)
  message(WARNING "no python3 with numpy and matplotlib found: plot_run_synthetic will fail "
                  "(apt-get install python3-numpy python3-matplotlib)")
  set(vl_plot_python python3)
endif()

add_test(NAME plot_run_synthetic
         COMMAND ${vl_plot_python} ${CMAKE_CURRENT_SOURCE_DIR}/test_plot_run.py)
set_tests_properties(plot_run_synthetic PROPERTIES LABELS "unit;fast" TIMEOUT 120
                     ENVIRONMENT "MPLBACKEND=Agg;MPLCONFIGDIR=${CMAKE_CURRENT_BINARY_DIR}/mpl")
