"""Episode logs and pictures: MCAP logs written and read, the episode figure and video. Imports nothing of eval.env."""
