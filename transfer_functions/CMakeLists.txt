# transfer_functions: filled in by its issue.
