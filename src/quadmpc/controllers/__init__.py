"""Controllers: the interface every law flies on, and the registry of names."""
