"""Executing the plan: robot drivers, each agent's executor, the
coordinator's mission tracking, the timeline, its checker and pictures."""
