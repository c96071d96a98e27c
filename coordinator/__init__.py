"""The coordinator: runs the agents and turns their reports into a plan.
Its sans-I/O core (core.py), the Zenoh coordinator (swarm.py), the in-process
runtime and planner (inprocess.py, planner.py) and the plan's assembly from
the robots' reports (plan.py)."""
