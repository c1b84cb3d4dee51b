"""A simulated run and its metrics.

:class:`TrackingResult` holds the time series of one run (sampled at the control period) and
:meth:`TrackingResult.summary` the numbers a user checks first: per joint, the worst signed margin
to each bound (negative = crossed; taken over the plant's integration substeps too, so a crossing
between two samples is not missed), samples outside the bounds, RMS tracking error (whole run and
after a settling time), peak |τ| over the effort limit, fraction of saturated samples, and the
parameter-estimate error.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .bounds import JointBounds
from .errors import PinbarrierError, ResultFileError

FloatArray = NDArray[np.float64]
_ARRAYS = ("t", "q", "dq", "q_des", "dq_des", "ddq_des", "tau", "tau_cmd", "theta_hat", "theta_true", "fine_margins")


class RunStatus(str, Enum):
    """How a run ended."""

    COMPLETED = "completed"
    """Ran to the end."""
    CONTROLLER_NONFINITE = "non-finite controller output"
    """The law raised :class:`~pinbarrier.errors.NonFiniteError` (e.g. the state left a barrier's domain)."""
    PLANT_NONFINITE = "non-finite plant state"
    """The simulated state stopped being finite."""
    BOUND_CROSSED = "bound crossed"
    """Continuous time: the solution reached a bound where the law is undefined (an event on the dense output)."""
    INTEGRATION_STOPPED = "integration stopped"
    """Continuous time: the integrator ran out of its step budget or stalled in a stiff stretch (the
    solution so far is kept, and it was finite and inside the law's domain)."""

    @property
    def finite(self) -> bool:
        """Whether every number of the run stayed finite."""
        return self in (RunStatus.COMPLETED, RunStatus.BOUND_CROSSED, RunStatus.INTEGRATION_STOPPED)


@dataclass
class TrackingResult:
    """Time series of a run; arrays have the time axis first.

    ``tau`` is the torque applied to the plant (after effort saturation), ``tau_cmd`` what the
    controller asked for. ``fine_margins`` (4, nv) are the worst margins seen on every plant
    substep, in the order of :meth:`JointBounds.margins`.
    """

    t: FloatArray
    q: FloatArray
    dq: FloatArray
    q_des: FloatArray
    dq_des: FloatArray
    ddq_des: FloatArray
    tau: FloatArray
    tau_cmd: FloatArray
    theta_hat: FloatArray
    theta_true: FloatArray
    fine_margins: FloatArray
    bounds: JointBounds
    effort_limit: FloatArray
    controller: str
    joint_names: tuple[str, ...]
    robot_name: str = "robot"
    urdf_path: str | None = None
    mode: str = "sampled"
    control_period: float = 1e-3
    message: str = "completed"
    status: RunStatus = RunStatus.COMPLETED
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.status = RunStatus(self.status)

    @property
    def nv(self) -> int:
        return int(self.q.shape[1])

    @property
    def completed(self) -> bool:
        return self.status is RunStatus.COMPLETED

    @property
    def finite(self) -> bool:
        return self.status.finite

    def summary(self, settle_time: float | None = None) -> dict[str, Any]:
        """Metrics of the run as a JSON-ready dict (lists are per joint)."""
        b = self.bounds
        if settle_time is None:
            settle_time = min(5.0, 0.5 * float(self.t[-1])) if len(self.t) else 0.0
        m = np.array(b.margins(self.q, self.dq)) if len(self.t) else np.full((4, 0, self.nv), np.inf)
        worst = np.minimum(m.min(axis=1) if m.shape[1] else np.inf, self.fine_margins)
        outside = (m <= 0).any(axis=0).sum(axis=0) if m.shape[1] else np.zeros(self.nv, int)
        err = self.q - self.q_des
        derr = self.dq - self.dq_des
        late = self.t >= settle_time
        with np.errstate(invalid="ignore", divide="ignore"):
            peak_ratio = np.abs(self.tau_cmd).max(axis=0) / self.effort_limit if len(self.t) else np.zeros(self.nv)
            saturated = np.abs(self.tau_cmd) > self.effort_limit
        theta_err = self.theta_hat[-1] - self.theta_true if len(self.t) else np.zeros_like(self.theta_true)
        return {
            "robot": self.robot_name,
            "controller": self.controller,
            "mode": self.mode,
            "duration": float(self.t[-1] + self.control_period) if len(self.t) else 0.0,
            "completed": self.completed,
            "finite": self.finite,
            "status": self.status.value,
            "message": self.message,
            "joints": list(self.joint_names),
            "position_margin_lower": worst[0].tolist(),
            "position_margin_upper": worst[1].tolist(),
            "velocity_margin_lower": worst[2].tolist(),
            "velocity_margin_upper": worst[3].tolist(),
            "worst_position_margin": float(np.min(worst[:2])),
            "worst_velocity_margin": float(np.min(worst[2:])),
            "samples_outside": outside.tolist(),
            "inside": bool(np.min(worst) > 0),
            "rms_error": _rms(err).tolist(),
            "rms_velocity_error": _rms(derr).tolist(),
            "settle_time": float(settle_time),
            "rms_error_settled": _rms(err[late]).tolist(),
            "peak_torque_ratio": np.where(np.isfinite(peak_ratio), peak_ratio, 0.0).tolist(),
            "saturated_fraction": float(saturated.any(axis=1).mean()) if len(self.t) else 0.0,
            "parameter_error_norm": float(np.linalg.norm(theta_err)),
            "parameter_error_max": float(np.abs(theta_err).max()) if theta_err.size else 0.0,
        }

    def format_summary(self, settle_time: float | None = None) -> str:
        """The summary as a fixed-width table, one row per joint."""
        s = self.summary(settle_time)
        head = f"{s['robot']} / {s['controller']} ({s['mode']}, {s['duration']:.3g} s): {s['message']}"
        cols = (
            "joint",
            "q margin lo",
            "q margin up",
            "dq margin lo",
            "dq margin up",
            "outside",
            "rms err",
            f"rms>{s['settle_time']:.3g}s",
            "peak|tau|/lim",
        )
        width = max([12, *(len(n) for n in s["joints"])])  # joint names whole (lbr_iiwa_joint_1), never cut
        rows = [" | ".join([f"{cols[0]:>{width}}", *(f"{c:>12}" for c in cols[1:])])]
        for i, name in enumerate(s["joints"]):
            vals = (
                s["position_margin_lower"][i],
                s["position_margin_upper"][i],
                s["velocity_margin_lower"][i],
                s["velocity_margin_upper"][i],
            )
            cells = [
                f"{name:>{width}}",
                *(f"{v:12.4g}" for v in vals),
                f"{s['samples_outside'][i]:12d}",
                f"{s['rms_error'][i]:12.4g}",
                f"{s['rms_error_settled'][i]:12.4g}",
                f"{s['peak_torque_ratio'][i]:12.3g}",
            ]
            rows.append(" | ".join(cells))
        tail = (
            f"inside: {s['inside']}   finite: {s['finite']}   saturated: {100 * s['saturated_fraction']:.2f} %   "
            f"|theta_hat - theta|: {s['parameter_error_norm']:.4g}"
        )
        return "\n".join([head, *rows, tail])

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | Path) -> Path:
        """Write a lossless ``.npz`` (arrays as they are, the rest as JSON)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            f.name: getattr(self, f.name).value if f.name == "status" else getattr(self, f.name)
            for f in fields(self)
            if f.name not in _ARRAYS and f.name not in ("bounds", "effort_limit")
        }
        meta["joint_names"] = list(self.joint_names)
        arrays = {k: getattr(self, k) for k in _ARRAYS}
        arrays.update(
            {f"bounds_{k}": np.asarray(getattr(self.bounds, k)) for k in ("q_lower", "q_upper", "dq_lower", "dq_upper")}
        )
        arrays["effort_limit"] = self.effort_limit
        tmp = path.with_name(path.name + ".tmp.npz")
        try:
            np.savez(tmp, meta=np.array(json.dumps(meta)), **arrays)
            tmp.replace(path)  # nothing half-written under the real name
        finally:
            tmp.unlink(missing_ok=True)
        return path

    @classmethod
    def load(cls, path: str | Path) -> TrackingResult:
        """Read a file written by :meth:`save`; ResultFileError if it is missing, truncated or another file."""
        import zipfile

        path = Path(path)
        if not path.is_file():
            raise ResultFileError(f"run file not found: {path}" + (" (it is a folder)" if path.is_dir() else ""))
        what = f"{path} is not a pinbarrier run (a .npz written by `pinbarrier track --out` or TrackingResult.save)"
        try:
            z = np.load(path, allow_pickle=False)
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise ResultFileError(f"{what}: it holds a single array, not a run")
            with z:
                if "meta" not in z.files:
                    raise ResultFileError(f"{what}: it has no 'meta' entry")
                meta: dict[str, Any] = json.loads(str(z["meta"]))  # allow_pickle=False: an object array raises here
                missing = [k for k in (*_ARRAYS, "effort_limit") if k not in z.files]
                if missing:
                    raise ResultFileError(f"{what}: it has no {missing[:3]} entries")
                arrays: dict[str, Any] = {k: z[k] for k in _ARRAYS}
                names = tuple(meta.pop("joint_names"))
                if "status" not in meta:  # written before RunStatus: infer it from the old fields
                    finite = meta.get("finite", True)
                    done = meta.get("message") == "completed"
                    meta["status"] = (
                        RunStatus.COMPLETED
                        if done
                        else (RunStatus.BOUND_CROSSED if finite else RunStatus.CONTROLLER_NONFINITE)
                    )
                meta.pop("finite", None)
                bounds = JointBounds(
                    z["bounds_q_lower"], z["bounds_q_upper"], z["bounds_dq_lower"], z["bounds_dq_upper"], names
                )
                effort = z["effort_limit"]
            return cls(**arrays, bounds=bounds, effort_limit=effort, joint_names=names, **meta)
        except ResultFileError:
            raise
        except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile, PinbarrierError) as exc:
            # truncated zip (BadZipFile, EOFError), not a zip (ValueError/OSError), bad meta (JSONDecodeError, KeyError)
            raise ResultFileError(f"{what}, or it is damaged (truncated?): {type(exc).__name__}: {exc}") from exc


def _rms(x: FloatArray) -> FloatArray:
    if x.shape[0] == 0:
        return np.full(x.shape[1], np.nan)
    return np.sqrt(np.mean(x**2, axis=0))
