"""graspkit's built-in plugin modules, registered through the same hooks third parties use."""
