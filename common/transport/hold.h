// The hold message of a paused run (ctl::RunHeld, idl/vorloop_control.idl): the orchestrator's
// Barrier writes it while the loop is paused, the StepServer counts it as activity for its idle
// backstop (docs/control.md, "Pause and the servers' idle backstop").
#pragma once

#include <string_view>

#include "common/transport/msg_traits.h"
#include "vorloop/vorloop_controlPubSubTypes.h"

namespace vorloop::transport {

template <>
struct MsgTraits<vorloop::ctl::RunHeld> {
  using PubSubType = vorloop::ctl::RunHeldPubSubType;
};

namespace topics {
/// Orchestrator -> all servers of the run (run partition): ctl::RunHeld while paused.
inline constexpr std::string_view kHold = "vl/hold";
}  // namespace topics

}  // namespace vorloop::transport
