"""Results across runs: the runs behind the tables of README.md and docs/results.md, and the tables."""
