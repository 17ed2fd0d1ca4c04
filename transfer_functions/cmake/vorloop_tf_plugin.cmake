# vorloop_add_tf_plugin(<target> SOURCES <src>... [OUTPUT_NAME <name>])
#
# Builds a TF plugin as a MODULE library that exports only `vl_tf_entry`: hidden visibility (also
# for inline functions, so no STB_GNU_UNIQUE symbols keep it loaded forever) and a linker version
# script that makes every other symbol local, including those of static libraries linked into it.
# Used in-tree and installed with the SDK for out-of-tree plugins (docs/writing_a_tf_plugin.md).
function(vorloop_add_tf_plugin target)
  set(map ${CMAKE_CURRENT_FUNCTION_LIST_DIR}/vl_tf_plugin.map)
  cmake_parse_arguments(ARG "" "OUTPUT_NAME" "SOURCES" ${ARGN})
  add_library(${target} MODULE ${ARG_SOURCES})
  target_link_libraries(${target} PRIVATE vorloop::tf_sdk)
  set_target_properties(${target} PROPERTIES
    C_VISIBILITY_PRESET hidden
    CXX_VISIBILITY_PRESET hidden
    VISIBILITY_INLINES_HIDDEN ON
    LINK_DEPENDS ${map})
  if(ARG_OUTPUT_NAME)
    set_target_properties(${target} PROPERTIES OUTPUT_NAME ${ARG_OUTPUT_NAME})
  endif()
  target_link_options(${target} PRIVATE "LINKER:--version-script=${map}"
                      "LINKER:--no-undefined")
endfunction()
