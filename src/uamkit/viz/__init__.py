"""Pictures of a run (plots, keyframes, animation, report). Reads results only."""
