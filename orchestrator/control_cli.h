// `orchestrator ps`, `orchestrator control`, `orchestrator swap` (docs/control.md).
#pragma once

#include <string>
#include <vector>

namespace vorloop::orchestrator {

/// True for the subcommands ControlMain handles.
bool IsControlCommand(const std::string& arg);
/// Runs one of them; args[0] is the subcommand. Returns the exit code (0 ok, 1 refused or
/// failed, 2 bad arguments, 3 no run answered).
int ControlMain(const std::vector<std::string>& args);
/// Their usage lines, for the binary's usage text.
const char* ControlUsage();

}  // namespace vorloop::orchestrator
