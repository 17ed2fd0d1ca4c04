// Maps each wire type to its fastddsgen-generated TopicDataType (one specialization per message).
#pragma once

#include "ros2/sensor_msgs_JointStatePubSubTypes.h"
#include "vorloop/vorloop_msgsPubSubTypes.h"

namespace vorloop::transport {

template <class Msg>
struct MsgTraits;  // undefined for types that are not wire types

#define VL_MSG_TRAITS(Msg)              \
  template <>                           \
  struct MsgTraits<Msg> {               \
    using PubSubType = Msg##PubSubType; \
  }
VL_MSG_TRAITS(vorloop::msg::StepRequest);
VL_MSG_TRAITS(vorloop::msg::StepReply);
VL_MSG_TRAITS(vorloop::msg::ServerHello);
VL_MSG_TRAITS(vorloop::msg::Shutdown);
VL_MSG_TRAITS(vorloop::msg::BrainInput);
VL_MSG_TRAITS(vorloop::msg::BrainOutput);
VL_MSG_TRAITS(vorloop::msg::JointCommands);
VL_MSG_TRAITS(vorloop::msg::JointState);
VL_MSG_TRAITS(sensor_msgs::msg::JointState);
#undef VL_MSG_TRAITS

}  // namespace vorloop::transport
