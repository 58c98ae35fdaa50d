"""The world an episode runs in: a home, the robot and the task composed (World, the visibility rule,
the episode protocol)."""
