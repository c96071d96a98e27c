"""The deterministic fault simulation: the agents and the coordinator's core
in one process on a fake clock, with seeded message loss, duplication,
delays, kills and pauses (simulation.py, faults.py), and its replay command
``python -m sim`` (replay.py)."""
from .faults import Faults
from .simulation import SimResult, Simulation

__all__ = ["Faults", "SimResult", "Simulation"]
