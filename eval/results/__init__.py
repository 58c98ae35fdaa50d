"""Results across runs: the generated tables of README.md and docs/results.md."""
