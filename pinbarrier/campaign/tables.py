"""The campaign's tables: aggregation per (plant, robot, law) and Markdown."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .design import _ROBOT_ID
from .run import LAWS


def _pct(x: Sequence[float], p: float) -> float:
    a = np.asarray([v for v in x if np.isfinite(v)], dtype=float)
    return float(np.percentile(a, p)) if a.size else math.nan


def aggregate(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (plant, robot, law): the campaign table (see :func:`format_table` for columns)."""
    keys = sorted(
        {(r["plant"], r["robot"], r["law"]) for r in rows},
        key=lambda k: (k[0], _ROBOT_ID[k[1]], LAWS.index(k[2]) if k[2] in LAWS else 99),
    )
    table = []
    for plant, robot, law in keys:
        rs = [r for r in rows if (r["plant"], r["robot"], r["law"]) == (plant, robot, law)]
        feas = [r for r in rs if r["feasible"]]
        table.append(
            {
                "plant": plant,
                "robot": robot,
                "law": law,
                "trials": len(rs),
                "infeasible": len(rs) - len(feas),
                "redrawn": sum(r["draws"] > 1 for r in rs),
                "violations": sum(r["violated"] for r in feas),
                "violations_infeasible": sum(r["violated"] for r in rs if not r["feasible"]),
                "worst_position_violation": max((r["position_violation"] for r in rs), default=0.0),
                "worst_velocity_violation": max((r["velocity_violation"] for r in rs), default=0.0),
                "non_finite": sum(not r["finite"] for r in rs),
                "rms_median": _pct([r["rms"] for r in feas], 50),
                "rms_p95": _pct([r["rms"] for r in feas], 95),
                "peak_torque_p95": _pct([r["peak_torque_ratio"] for r in rs], 95),
                "peak_torque_max": max((r["peak_torque_ratio"] for r in rs), default=0.0),
                "saturated_fraction": float(np.mean([r["saturated_fraction"] for r in rs])) if rs else 0.0,
                "step_time_ms": 1e3 * float(np.mean([r["step_time"] for r in rs])) if rs else 0.0,
            }
        )
    return table


def rms_ratio(
    rows: Sequence[dict[str, Any]], law: str = "barrier", reference: str = "slotine_li"
) -> list[dict[str, Any]]:
    """Per (plant, robot): ``law``'s tracking RMS against ``reference``'s on the feasible trials where
    ``reference`` stayed inside and finite (median of each, and the 95th percentile of per-trial ratios)."""
    out = []
    for plant, robot in sorted({(r["plant"], r["robot"]) for r in rows}, key=lambda k: (k[0], _ROBOT_ID[k[1]])):
        ref = {r["index"]: r for r in rows if (r["plant"], r["robot"], r["law"]) == (plant, robot, reference)}
        mine = {r["index"]: r for r in rows if (r["plant"], r["robot"], r["law"]) == (plant, robot, law)}
        common = [i for i in ref if i in mine and ref[i]["feasible"] and not ref[i]["violated"] and ref[i]["finite"]]
        a = [mine[i]["rms"] for i in common]
        b = [ref[i]["rms"] for i in common]
        ratios = [x / y for x, y in zip(a, b, strict=True) if y > 0]
        out.append(
            {
                "plant": plant,
                "robot": robot,
                "trials": len(common),
                "rms_law_median": _pct(a, 50),
                "rms_reference_median": _pct(b, 50),
                "median_ratio": (_pct(a, 50) / _pct(b, 50)) if common else math.nan,
                "ratio_p95": _pct(ratios, 95),
            }
        )
    return out


def format_table(table: Sequence[dict[str, Any]]) -> str:
    """Markdown table of :func:`aggregate`'s rows."""
    head = (
        "| plant | robot | law | trials | infeasible | trials violating (feasible) | worst q violation [rad] "
        "| worst dq violation [rad/s] | non-finite | RMS median [rad] | RMS p95 [rad] | peak τ/effort p95 | "
        "peak τ/effort max | saturated fraction | step time [ms] |"
    )
    sep = "|" + "---|" * 15
    lines = [head, sep]
    for r in table:
        lines.append(
            f"| {r['plant']} | {r['robot']} | {r['law']} | {r['trials']} | {r['infeasible']} | {r['violations']} | "
            f"{r['worst_position_violation']:.3g} | {r['worst_velocity_violation']:.3g} | {r['non_finite']} | "
            f"{r['rms_median']:.3g} | {r['rms_p95']:.3g} | {r['peak_torque_p95']:.3g} | {r['peak_torque_max']:.3g} | "
            f"{r['saturated_fraction']:.3g} | {r['step_time_ms']:.3g} |"
        )
    return "\n".join(lines)


def format_ratio(rows: Sequence[dict[str, Any]]) -> str:
    """Markdown table of :func:`rms_ratio`'s rows."""
    lines = [
        "| plant | robot | trials (Slotine–Li inside) | barrier RMS median | Slotine–Li RMS median | ratio of medians "
        "| per-trial ratio p95 |",
        "|" + "---|" * 7,
    ]
    for r in rows:
        lines.append(
            f"| {r['plant']} | {r['robot']} | {r['trials']} | {r['rms_law_median']:.3g} | "
            f"{r['rms_reference_median']:.3g} | {r['median_ratio']:.3g} | {r['ratio_p95']:.3g} |"
        )
    return "\n".join(lines)
