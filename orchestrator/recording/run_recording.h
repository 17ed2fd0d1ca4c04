// Starting the recording of a run (RunExperiment): the file's name, its provenance.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>

#include "orchestrator/closed_loop.h"
#include "orchestrator/recording/recorder.h"
#include "orchestrator/tf_chain.h"

namespace vorloop::orchestrator::recording {

/// DIR/recording.mcap for a new run; DIR/recording-<checkpoint>.mcap for a run resumed from
/// <checkpoint> (the recording of the windows before it stays untouched).
std::filesystem::path RecordingPath(const RunOptions& options);

/// Creates the recording of `config`'s run with its provenance: the experiment config and every
/// participant config and URDF as attachments; seeds, trial layout, run_id, the SHA-256 of every
/// plugin .so with its parameters, versions, the git revision (if options.git_revision is set),
/// the command line as metadata "provenance". Throws std::runtime_error naming the file.
std::unique_ptr<Recorder> StartRecording(const ExperimentConfig& config, const RunOptions& options,
                                         const LinkSet& links, uint64_t run_id);

/// The git revision of the source tree at `source_dir`, read from its .git files (HEAD, loose or
/// packed refs; a worktree's "gitdir:" file is followed). "" if unknown. Never runs git.
std::string GitRevision(const std::filesystem::path& source_dir);

}  // namespace vorloop::orchestrator::recording
