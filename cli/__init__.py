"""The ``astc-swarm`` command line (``[project.scripts]``): the parser
(parser.py) and the commands (commands.py)."""
from .commands import main
from .parser import build_parser

__all__ = ["main", "build_parser"]
