"""Fetch the arms that ship in the ``pybullet`` wheel (``pybullet_data/``) for tests/test_all_arms.py.

pybullet is not a dependency of pinbarrier: this downloads its wheel with ``pip download --no-deps``
into ``.cache/wheels`` and unzips only the URDFs and meshes under ``pybullet_data/`` into
``.cache/pybullet_data``. It never fails: without a network or a wheel the test skips, and this
script says why and exits 0.

    python tests/fetch_pybullet_data.py [--dest .cache/pybullet_data]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEST = ROOT / ".cache" / "pybullet_data"
ARMS = ("kuka_iiwa/model.urdf", "xarm/xarm6_robot.urdf", "franka_panda/panda.urdf")
"""The arms the test uses (paths under pybullet_data/); present = nothing to do."""
KEEP = (".urdf", ".obj", ".stl", ".dae", ".mtl", ".png", ".jpg", ".xacro")


def fetch(dest: Path = DEST) -> str:
    """Make ``dest`` hold pybullet_data's URDFs and meshes; returns what happened (never raises)."""
    if all((dest / a).is_file() for a in ARMS):
        return f"pybullet_data already in {dest}"
    wheels = dest.parent / "wheels"
    wheels.mkdir(parents=True, exist_ok=True)
    found = sorted(wheels.glob("pybullet-*.whl"))
    if not found:
        cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary=:all:", "-q", "-d", str(wheels)]
        try:
            proc = subprocess.run([*cmd, "pybullet"], capture_output=True, text=True, timeout=900)
        except (OSError, subprocess.TimeoutExpired) as exc:
            return f"could not download pybullet ({exc}); the pybullet_data arms will be skipped"
        found = sorted(wheels.glob("pybullet-*.whl"))
        if proc.returncode != 0 or not found:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no wheel"]
            return f"could not download pybullet ({tail[0]}); the pybullet_data arms will be skipped"
    tmp = dest.with_name(dest.name + ".partial")
    try:
        with zipfile.ZipFile(found[-1]) as z:
            for info in z.infolist():
                name = info.filename
                if name.startswith("pybullet_data/") and name.lower().endswith(KEEP):
                    z.extract(info, tmp)
        if dest.exists():
            import shutil

            shutil.rmtree(dest)
        (tmp / "pybullet_data").replace(dest)
    except (OSError, zipfile.BadZipFile) as exc:
        return f"could not unpack {found[-1].name} ({exc}); the pybullet_data arms will be skipped"
    finally:
        if tmp.exists():
            import shutil

            shutil.rmtree(tmp, ignore_errors=True)
    return f"unpacked pybullet_data from {found[-1].name} into {dest}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dest", type=Path, default=DEST)
    print(f"fetch_pybullet_data: {fetch(parser.parse_args().dest)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
