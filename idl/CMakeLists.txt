# vorloop::msgs: the wire types. C++ is generated from the IDL files at build time by fastddsgen 2.3
# (toolchain note §2); nothing generated is committed.
find_program(VL_FASTDDSGEN fastddsgen REQUIRED)

set(VL_MSGS_GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/gen)

# vl_fastddsgen(<idl> <out_subdir> [extra fastddsgen flags...]): appends the generated sources to
# VL_MSGS_SOURCES in the caller's scope. Headers land in ${VL_MSGS_GEN_DIR}/<out_subdir>.
function(vl_fastddsgen idl subdir)
  get_filename_component(stem ${idl} NAME_WE)
  set(out ${VL_MSGS_GEN_DIR}/${subdir})
  set(srcs ${out}/${stem}.cxx ${out}/${stem}PubSubTypes.cxx ${out}/${stem}TypeObject.cxx)
  set(hdrs ${out}/${stem}.h ${out}/${stem}PubSubTypes.h ${out}/${stem}TypeObject.h)
  add_custom_command(
    OUTPUT ${srcs} ${hdrs}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${out}  # fastddsgen -d needs an existing directory
    COMMAND ${VL_FASTDDSGEN} -typeobject ${ARGN} -replace -d ${out} ${CMAKE_CURRENT_SOURCE_DIR}/${idl}
    COMMAND ${CMAKE_COMMAND} -DFILE=${out}/${stem}TypeObject.cxx -DSTEM=${stem}
            -P ${CMAKE_CURRENT_SOURCE_DIR}/register_types_once.cmake
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${idl} ${CMAKE_CURRENT_SOURCE_DIR}/register_types_once.cmake
    COMMENT "fastddsgen ${idl}"
    VERBATIM)
  set(VL_MSGS_SOURCES ${VL_MSGS_SOURCES} ${srcs} PARENT_SCOPE)
endfunction()

set(VL_MSGS_SOURCES)
vl_fastddsgen(vorloop_msgs.idl vorloop)
# -typeros2 renames the registered DDS types to ROS 2's (sensor_msgs::msg::dds_::JointState_);
# the C++ classes keep their plain names (sensor_msgs::msg::JointState).
vl_fastddsgen(ros2/sensor_msgs_JointState.idl ros2 -typeros2)

add_library(vorloop_msgs STATIC ${VL_MSGS_SOURCES})
add_library(vorloop::msgs ALIAS vorloop_msgs)
# Include as "vorloop/vorloop_msgs.h", "vorloop/vorloop_msgsPubSubTypes.h",
# "ros2/sensor_msgs_JointStatePubSubTypes.h". Generated code is not ours: no -Werror on it, and
# its directory is a SYSTEM include so its warnings do not reach the rooms that include it.
target_include_directories(vorloop_msgs SYSTEM PUBLIC ${VL_MSGS_GEN_DIR})
target_link_libraries(vorloop_msgs PUBLIC fastrtps fastcdr)
target_compile_features(vorloop_msgs PUBLIC cxx_std_20)
