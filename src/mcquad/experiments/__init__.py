"""Sweeps: specs (:mod:`.spec`), methods (:mod:`.methods`), the runner (:mod:`.runner`) and the reports
(:mod:`.stats`, :mod:`.tables`, :mod:`.figures`, :mod:`.render`).  See docs/DESIGN.md, "Experiments"."""
