"""The kernel cache's housekeeping (``pinbarrier/kernels.py``): old versions' folders are removed, recent ones and
the one in use are kept; the first use of a version is announced."""

from __future__ import annotations

import os
import time
from pathlib import Path

from pinbarrier import kernels


def test_old_versions_folders_are_pruned_recent_ones_kept(tmp_path: Path) -> None:
    now = time.time()
    for i in range(12):  # 12 older versions, one a day
        d = tmp_path / f"v{i:02d}"
        d.mkdir()
        (d / "x.nbi").write_text("")
        os.utime(d, (now - (i + 1) * 86400, now - (i + 1) * 86400))
    current = tmp_path / "current"
    kernels._prune(current, keep=8, idle_days=7.0)
    left = sorted(p.name for p in tmp_path.iterdir())
    # the current one, the 7 most recent others (kept whatever their age), and none idle beyond 7 days past those
    assert left == ["current", *[f"v{i:02d}" for i in range(7)]]
    kernels._prune(current, keep=2, idle_days=30.0)  # recent enough: nothing removed
    assert len(list(tmp_path.iterdir())) == 8


def test_compiled_before_sees_this_versions_cache() -> None:
    """After the test session's warm-up (tests/warm_kernels.py) the shared kernels are in the cache."""
    assert kernels.compiled_before("kernels")
    assert not kernels.compiled_before("no_such_module")
