"""30 Hz image-feature tracking for the fixed camera."""
