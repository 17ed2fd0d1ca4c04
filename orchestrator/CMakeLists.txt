# orchestrator: filled in by its issue.
