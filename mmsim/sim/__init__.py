"""Layer 6, the simulation: the runner that owns time and the MuJoCo state (`runner`), the disturbances it
applies (`disturbances`), its growing records (`records`) and how a run ends (`ending`)."""
