"""Runs the agents and turns their reports into a plan: the in-memory
runtime, the Zenoh coordinator, plan.json, pictures and the CLI."""
