"""Time-optimal references from waypoints (extra ``plan``, toppra)."""
