"""An episode: the two models behind one step interface, its rules as wrappers, and the runner."""
