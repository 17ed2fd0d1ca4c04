// Maps each wire type to its fastddsgen-generated TopicDataType (one specialization per message),
// and each payload type to the lockstep envelope that carries it (protocol v2).
#pragma once

#include "ros2/ros2_msgsPubSubTypes.h"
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
VL_MSG_TRAITS(vorloop::msg::StateRequest);
VL_MSG_TRAITS(vorloop::msg::StateReply);
VL_MSG_TRAITS(vorloop::msg::BrainInput);
VL_MSG_TRAITS(vorloop::msg::BrainOutput);
VL_MSG_TRAITS(vorloop::msg::JointCommands);
VL_MSG_TRAITS(vorloop::msg::JointState);
VL_MSG_TRAITS(vorloop::msg::BrainStep);
VL_MSG_TRAITS(vorloop::msg::BrainStepResult);
VL_MSG_TRAITS(vorloop::msg::BodyStep);
VL_MSG_TRAITS(vorloop::msg::BodyStepResult);
VL_MSG_TRAITS(sensor_msgs::msg::JointState);
VL_MSG_TRAITS(rosgraph_msgs::msg::Clock);
#undef VL_MSG_TRAITS

/// The envelopes of a server with input type In and output type Out: Step<In> = {request, input}
/// travels to the server, Result<Out> = {reply, output} back (idl/vorloop_msgs.idl, "envelopes").
template <class Payload>
struct Envelope;  // undefined for payloads that have no lockstep envelope

template <>
struct Envelope<vorloop::msg::BrainInput> {
  using type = vorloop::msg::BrainStep;
};
template <>
struct Envelope<vorloop::msg::BrainOutput> {
  using type = vorloop::msg::BrainStepResult;
};
template <>
struct Envelope<vorloop::msg::JointCommands> {
  using type = vorloop::msg::BodyStep;
};
template <>
struct Envelope<vorloop::msg::JointState> {
  using type = vorloop::msg::BodyStepResult;
};

template <class In>
using StepOf = typename Envelope<In>::type;
template <class Out>
using ResultOf = typename Envelope<Out>::type;

}  // namespace vorloop::transport
