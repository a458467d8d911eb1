"""30 Hz image-feature tracking for the fixed camera (tool-tip marker) and the eye-in-hand target."""
