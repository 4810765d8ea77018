import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
os.environ.setdefault("MPLBACKEND", "Agg")

from link_peer import tcp_pair  # noqa: E402,F401  (fixture: a pymavlink peer and our Link over loopback TCP)


def pytest_collection_modifyitems(config, items):
    """Every test of the real firmware is marked ``firmware`` and goes first, as one group on one
    worker (they wait mostly on the firmware's real time: EKF, run-up, flights); the tests of a file
    with a module-scoped fixture are one group (the fixture runs once); the rest go to whichever
    worker is free (``-n``, pyproject)."""
    import pytest
    from firmware import requires_firmware

    def is_firmware(item) -> bool:
        return any(m == requires_firmware.mark for m in item.iter_markers("skipif"))

    def has_module_fixture(item) -> bool:
        info = getattr(item, "_fixtureinfo", None)
        return info is not None and any(defs and defs[-1].scope in ("module", "package")
                                        for defs in info.name2fixturedefs.values())

    for item in items:
        if is_firmware(item):
            item.add_marker(pytest.mark.firmware)
            item.add_marker(pytest.mark.xdist_group("firmware"))
        elif has_module_fixture(item):
            item.add_marker(pytest.mark.xdist_group(item.path.name))
    items.sort(key=lambda it: not is_firmware(it))  # stable: collection order within each part
