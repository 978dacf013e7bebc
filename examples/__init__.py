"""Examples that use the twin from outside ``twin/`` (run from the repository root)."""
