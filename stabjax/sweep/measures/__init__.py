"""Measures over a point's trajectories: basin fraction and radius, settling-time order statistics."""
