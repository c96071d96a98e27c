import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

# The shared benchmark maps: ../shared/benchmarks beside the checkout, or
# wherever ASTC_BENCHMARKS says (as for ``astc-swarm bench``); tests that need
# them skip, saying where they looked, when they are not there.
BENCHMARKS = Path(os.environ.get("ASTC_BENCHMARKS") or ROOT.parent / "shared" / "benchmarks")


def pytest_collection_modifyitems(config, items):
    """ASTC_TEST_ORDER=reverse runs the tests in the reverse of file order
    (with ``-p no:randomly``), to flush out order dependence."""
    import os

    if os.environ.get("ASTC_TEST_ORDER") == "reverse":
        items.reverse()
