"""The Table I benchmark harness (paper §V): algorithms, runner, results files, summary.

Modules: `algorithms` (the `BenchmarkAlgorithm` port and the registry), `records` (the JSON
Lines results file), `runner` (jobs, shards, worker processes, replay check), `summary` (Table I
next to the paper's numbers, Markdown and plots), `presets` (``quick`` and ``paper``).
"""
