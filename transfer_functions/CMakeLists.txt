# transfer_functions: the VOR transfer-function math (vorloop::tf), the C plugin ABI and its SDK
# (vorloop::tf_sdk), the plugin host (vorloop::tf_host) and the four VOR TF plugins.

# Pure math of docs/model.md §6; linked by the plugins, the brain/body tests and tools.
add_library(vorloop_tf STATIC vor_tfs.cpp)
add_library(vorloop::tf ALIAS vorloop_tf)
target_link_libraries(vorloop_tf PUBLIC vorloop::common PRIVATE vorloop::build_flags)
target_compile_features(vorloop_tf PUBLIC cxx_std_20)

# Header-only plugin SDK: abi/vorloop_tf.h (C) and sdk/*.h (C++: ABI adapter, state, CDR views).
add_library(vorloop_tf_sdk INTERFACE)
add_library(vorloop::tf_sdk ALIAS vorloop_tf_sdk)
target_include_directories(vorloop_tf_sdk INTERFACE $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
                                                    $<INSTALL_INTERFACE:include>)
target_compile_features(vorloop_tf_sdk INTERFACE cxx_std_20)

# Host side: dlopen, ABI/id checks, port binding, stepping. Type-agnostic (names + CDR bytes);
# host/cdr_codec.h converts generated types (it needs fastcdr, linked here PUBLIC).
add_library(vorloop_tf_host STATIC host/plugin_host.cpp)
add_library(vorloop::tf_host ALIAS vorloop_tf_host)
target_link_libraries(vorloop_tf_host PUBLIC vorloop::tf_sdk fastcdr ${CMAKE_DL_LIBS}
                                      PRIVATE vorloop::build_flags)

include(cmake/vorloop_tf_plugin.cmake)

# The four VOR transfer functions (docs/model.md §6.1-6.4), loaded by the orchestrator as
# <plugin_dir>/libvl_tf_<name>.so.
foreach(tf head_twist sensory_activity error_activity eye_twist)
  vorloop_add_tf_plugin(vl_tf_${tf} SOURCES plugins/${tf}.cpp)
  target_link_libraries(vl_tf_${tf} PRIVATE vorloop::tf vorloop::build_flags)
endforeach()

add_subdirectory(examples/velocity_reflex)

# Installed SDK for out-of-tree plugins: headers, the CMake package and the plugin function.
install(FILES abi/vorloop_tf.h DESTINATION include/transfer_functions/abi COMPONENT tf_sdk)
install(FILES sdk/plugin.h sdk/state.h sdk/cdr.h sdk/vorloop_msgs_cdr.h
        DESTINATION include/transfer_functions/sdk COMPONENT tf_sdk)
install(FILES cmake/vorloop_tfConfig.cmake cmake/vorloop_tf_plugin.cmake cmake/vl_tf_plugin.map
        DESTINATION lib/cmake/vorloop_tf COMPONENT tf_sdk)
install(TARGETS vl_tf_head_twist vl_tf_sensory_activity vl_tf_error_activity vl_tf_eye_twist
        LIBRARY DESTINATION lib/vorloop/plugins COMPONENT tf_plugins)
