"""Sequential manipulation: scenario files, the scene state across steps, actions, and the
task runner that plans a whole scenario step by step (Secs. VI-VII)."""
