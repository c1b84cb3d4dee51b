"""Universal Robots UR5 (6 DoF) tracking sinusoids near its URDF limits, barrier vs Slotine–Li.

    python examples/ur5.py --out out/ur5

Same scenario as ``examples/panda.py`` (plant 20 % heavier than the model plus a 1 kg payload,
sinusoids at 90 % of each 5 %-shrunk range and up to 80 % of each velocity limit, 1 s ramp).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from panda import main

if __name__ == "__main__":
    main("ur5")
