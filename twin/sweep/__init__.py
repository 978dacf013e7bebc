"""``twin sweep SPEC.toml``: studies of many runs of one scenario over its parameters and
seeds, on Ray workers (local by default, a cluster by address), with a results table
(parquet and CSV) and a summary page.  docs/sweep.md.

- :mod:`.spec`: the sweep file (TOML), validated against the scenario's schema, expanded
  into runs (grid, random or Latin hypercube design, times the seeds);
- :mod:`.runner`: the runs on Ray actors, one per worker; resume, failures, Ctrl-C;
- :mod:`.results`: metrics by dotted path, the table (parquet, CSV);
- :mod:`.html`: ``summary.html``, one plot per metric and swept parameter;
- :mod:`.cli`: the command.

Importing this package imports nothing heavy: Ray is imported when a sweep starts.
"""
