# Writes OUT: the IDL file IN with ROS 2's DDS names, as rosidl generates them for DDS
# implementations (module <pkg>::msg::dds_, type name suffix "_"): sensor_msgs::msg::JointState
# becomes sensor_msgs::msg::dds_::JointState_. This is what fastddsgen -typeros2 registers, so an
# outside tool built from OUT matches our topics by type name. Assumes one struct per
# `module msg`, the layout of idl/ros2/ros2_msgs.idl.
file(READ ${IN} text)
string(REGEX REPLACE "//[^\n]*" "" text "${text}")
string(REGEX REPLACE "([a-z_]+)::msg::([A-Za-z0-9]+)" "\\1::msg::dds_::\\2_" text "${text}")
string(REGEX REPLACE "struct ([A-Za-z0-9]+) {" "struct \\1_ {" text "${text}")
string(REPLACE "module msg {" "module msg { module dds_ {" text "${text}")
string(REGEX REPLACE "};[ \n]*};[ \n]*};" "};\n};\n};\n};" text "${text}")
file(WRITE ${OUT} "${text}")
