"""What an episode is about: world files, obstacle types, robots and the bundled worlds."""
