"""Where an installed package's share files are, on every install this project runs on."""

from __future__ import annotations

import sys
from pathlib import Path

SOURCE_TREE = Path(__file__).resolve().parents[2]  # src/


def share_candidates(package: str, relative: str) -> list[Path]:
    """`share/<package>/<relative>` through the ament index, else in this Python's prefix (the
    pip venv is a ROS prefix, even with AMENT_PREFIX_PATH unset), else in the source tree:
    the places to look, best first."""
    candidates = [Path(sys.prefix) / "share" / package / relative,
                  SOURCE_TREE / package / relative]
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.insert(0, Path(get_package_share_directory(package)) / relative)
    except Exception:  # noqa: BLE001, S110 (not in the index: try the others)
        pass
    return candidates
