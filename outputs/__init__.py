"""What a run leaves behind, read from the plan dict alone: plan.json, the
PNG (plot.py), the GIF (animate.py), paths in metres (waypoints.py) and the
terminal summary (summary.py)."""
