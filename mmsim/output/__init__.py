"""Layer 5, outputs: a run's `Result` and its `verdict`, the summary JSON (`summary`), files written whole
(`files`), what a recorder receives (`frames`), the rerun recording (`recording`) and the paper's figures
(`plotting`)."""
