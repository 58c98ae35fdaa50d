"""What every protocol shares: the task (protocol), the metrics, the results tables and the provenance."""
