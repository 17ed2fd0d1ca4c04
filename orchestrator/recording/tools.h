// The recording's command-line tools (orchestrator inspect / export / recover, docs/recording.md).
// Each returns the process exit code and prints errors (naming the file, and the offset for bad
// content) to `err`; bad input never crashes.
#pragma once

#include <filesystem>
#include <ostream>
#include <string>

#include <nlohmann/json.hpp>

namespace vorloop::orchestrator::recording {

/// What `inspect` reports: channels (topic, type, schema encoding, message count), time range,
/// file size, chunks and their compression, metadata (provenance) and attachments. Reading the
/// summary only when the file has one; otherwise the file is scanned. Throws mcap::Error.
nlohmann::json Inspect(const std::filesystem::path& rec);

/// orchestrator inspect REC [--json]
int InspectMain(const std::filesystem::path& rec, bool json, std::ostream& out, std::ostream& err);
/// orchestrator export REC --topic T [--csv]: the channel decoded with the generated types of idl/
/// (one CSV row per message; see docs/recording.md for the columns of each type).
int ExportMain(const std::filesystem::path& rec, const std::string& topic, std::ostream& out,
               std::ostream& err);
/// orchestrator recover REC [--out F]: F defaults to REC with ".recovered.mcap".
int RecoverMain(const std::filesystem::path& rec, const std::filesystem::path& out,
                std::ostream& log, std::ostream& err);

}  // namespace vorloop::orchestrator::recording
