"""Compare two certified-campaign caches trial by trial (the same arms, indices, seed and plant).

    python benchmarks/compare_caches.py OLD.jsonl NEW.jsonl

Prints, per arm and plant, over the trials present in both: trials, accepted in each, accepted in one only,
crossings and non-finite runs of the certified law and runs with an uncertified sample in each, and the median
ratio of the certified law's RMS (new / old) over the trials both accepted, and the trials whose rows are the same
in every field but the certificate's time ``cert_s`` (every law's RMS, margins, clipped and second-route samples
to the bit). Used to check that a change of the layer's code (same declared sets) keeps its outcomes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from certified_campaign import _key, read_rows


def main() -> None:
    old, new = ({_key(r): r for r in read_rows(Path(p))} for p in sys.argv[1:3])
    both = sorted(set(old) & set(new), key=lambda k: (k[0], k[4], k[1]))
    print("| arm | plant | trials | accepted old / new | accepted in one only | crossed old / new "
          "| non-finite old / new | uncertified runs old / new | RMS new / old (median) | identical rows |")  # fmt: skip
    print("|" + "---|" * 10)
    groups: dict[tuple[str, str], list[tuple[dict, dict]]] = {}
    for k in both:
        groups.setdefault((k[0], k[4]), []).append((old[k], new[k]))
    for (arm, plant), pairs in groups.items():
        acc = [(a.get("accepted", False), b.get("accepted", False)) for a, b in pairs]
        cert = [(a.get("certified"), b.get("certified")) for a, b in pairs]

        def count(i: int, f: str, cert: list = cert) -> int:  # type: ignore[type-arg]
            return sum(1 for c in cert if c[i] and (c[i][f] if f != "finite" else not c[i][f]))

        unc = [sum(1 for c in cert if c[i] and c[i]["uncertified"] > 0) for i in (0, 1)]
        ratios = [c[1]["rms"] / c[0]["rms"] for c in cert if c[0] and c[1] and c[0].get("rms", 0) > 0 and "rms" in c[1]]
        print(f"| {arm} | {plant} | {len(pairs)} | {sum(a for a, _ in acc)} / {sum(b for _, b in acc)} "
              f"| {sum(a != b for a, b in acc)} | {count(0, 'crossed')} / {count(1, 'crossed')} "
              f"| {count(0, 'finite')} / {count(1, 'finite')} | {unc[0]} / {unc[1]} "
              f"| {np.median(ratios) if ratios else float('nan'):.3f} | {sum(_same(a, b) for a, b in pairs)} |")  # fmt: skip


def _same(a: dict, b: dict) -> bool:  # type: ignore[type-arg]
    """The two rows agree in every field but the certificate's wall time."""
    return {k: v for k, v in a.items() if k != "cert_s"} == {k: v for k, v in b.items() if k != "cert_s"}


if __name__ == "__main__":
    main()
