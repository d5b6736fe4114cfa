"""What runs leave behind: summaries and JSON (:mod:`.summary`), rerun recordings
(:mod:`.recording`, the one module that knows rerun) and figures (:mod:`.figures`,
matplotlib)."""
