"""What an episode is worth: the metrics table, the optimum, and the episode result."""
