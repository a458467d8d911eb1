"""Adaptive visual position/force control, trajectory designer, visual-servo library."""
