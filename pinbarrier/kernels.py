r"""Compiled per-sample kernels shared by every law, and the machinery a law's own kernels use.

A law's math is written once, as plain Python over float64 arrays (one loop over the joints),
and compiled by numba: at :math:`n = 7` a numpy call on a small array costs 0.3–0.5 µs whatever
it computes, so the per-call overhead, not the arithmetic, would dominate a 1 kHz loop. The
same function is the readable statement of the law and the loop that runs it.

A law keeps its per-joint constants in one table ``P`` of shape (n, k) whose columns are named by
a ``NamedTuple`` (:func:`columns`): a kernel reads ``P[j, C.lam]``, and numba folds ``C.lam``
(a module-level constant) into the index. This module imports nothing of pinbarrier.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def _cache_dir() -> str | None:
    """Where numba keeps the compiled kernels: one folder per exact source of the modules that hold compiled code.

    numba's own cache (``__pycache__``, keyed per file by its time stamp) does not see a change to a function that
    another file's cached kernel calls and compiled in: after such a change, or an upgrade that leaves old cache
    files behind, the old and the new code are mixed (seen: ``NRT_adapt_ndarray_to_python: descr is NULL`` from
    the safety layer after plant_set.py changed and filter.py did not). None when ``NUMBA_CACHE_DIR`` is set (the
    user's choice stands)."""
    import hashlib
    import os
    from pathlib import Path

    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    root = Path(__file__).resolve().parent
    digest = hashlib.sha1()
    for path in sorted(root.rglob("*.py")):
        text = path.read_bytes()
        if b"jit" in text or b"vectorize" in text:
            digest.update(path.relative_to(root).as_posix().encode() + b"\0" + text)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    folder = base / "pinbarrier" / "numba" / digest.hexdigest()[:16]
    _prune(folder)
    return str(folder)


KEEP_CACHES = 8
"""How many versions' kernel folders :func:`_cache_dir` keeps (each some 30 MB): the most recently used."""


def _prune(folder: Any, keep: int = KEEP_CACHES, idle_days: float = 7.0) -> None:
    """Mark ``folder`` used now, and remove the other versions' folders beyond the ``keep`` most recently used that
    no process has used for ``idle_days`` (another installed version may still be running with its own)."""
    import shutil
    import time

    try:
        folder.mkdir(parents=True, exist_ok=True)
        folder.touch()
        others = sorted((p for p in folder.parent.iterdir() if p.is_dir() and p != folder),
                        key=lambda p: p.stat().st_mtime, reverse=True)  # fmt: skip
        for old in others[max(0, keep - 1) :]:
            if time.time() - old.stat().st_mtime > idle_days * 86400:
                shutil.rmtree(old, ignore_errors=True)
    except OSError:  # a read-only or shared home: the cache still works, only nothing is cleaned
        pass


def compiled_before(module: str) -> bool:
    """Whether the kernel cache holds compiled code of the module ``module`` (e.g. ``"filter"``) for this version:
    if not, its first use compiles it (a minute or more on a small machine)."""
    from pathlib import Path

    folder = _folder if _folder is not None else _numba_config.CACHE_DIR  # type: ignore[attr-defined]
    return bool(folder) and any(Path(folder).rglob(f"{module}.*.nbi"))


try:
    import numba
    from numba.core import config as _numba_config

    _folder = _cache_dir()
    if _folder is not None:  # read when each kernel below is decorated (numba's cache locator), so set it first
        _numba_config.CACHE_DIR = _folder  # type: ignore[attr-defined]

    jit: Callable[[Any], Any] = numba.njit(cache=True, nogil=True)
    COMPILED = True

    def vectorize(signature: str) -> Callable[[Any], Any]:
        """A scalar function compiled into a numpy ufunc (broadcasting from Python, scalar calls from kernels)."""
        return numba.vectorize([signature], cache=True, nopython=True)  # type: ignore[no-any-return]

except ImportError:  # pragma: no cover - numba is a dependency

    def jit(f: Any) -> Any:
        return f

    def vectorize(signature: str) -> Callable[[Any], Any]:
        return np.vectorize  # type: ignore[return-value]

    COMPILED = False

T = TypeVar("T", bound=NamedTuple)

# Rows of the ``out`` buffer every terms kernel fills: the regressor's inputs and the feedback.
V_PLUS, V_MINUS, DDQ_R, FB, W, DQ_R = range(6)
"""``out[V_PLUS] = (dq + dq_r)/2``, ``out[V_MINUS] = (dq - dq_r)/2`` (the regressor's velocity
arguments, theory §3), ``out[DDQ_R] = ddq_r``, ``out[DQ_R] = dq_r``,
``out[FB]`` = :math:`\\tau_{fb}`, ``out[W]`` = :math:`w`, the adaptation signal of
:math:`\\dot{\\hat\\theta} = -\\Gamma Y^T w`."""


def columns(cls: type[T]) -> T:
    """The column indices of a parameter table: ``columns(P).lam == P._fields.index("lam")``."""
    return cls(*range(len(cls._fields)))


def table(cls: type[NamedTuple], values: Mapping[str, ArrayLike], n: int) -> FloatArray:
    """The (n, len(cls._fields)) float table of a law's per-joint constants (booleans as 0/1)."""
    missing = set(cls._fields) - set(values)
    if missing:
        raise KeyError(f"{cls.__name__}: no value for {sorted(missing)}")
    cols = [np.broadcast_to(np.asarray(values[c], dtype=float), (n,)) for c in cls._fields]
    return np.ascontiguousarray(np.column_stack(cols))


@jit
def put(out, j, v, dq_r, ddq_r, fb, w):  # type: ignore[no-untyped-def]
    """Joint ``j``'s column of a terms kernel's ``out``: the regressor's velocity arguments
    :math:`(\\dot q \\pm \\dot q_r)/2` (theory §3), :math:`\\ddot q_r`, :math:`\tau_{fb}`, :math:`w`, :math:`\\dot q_r`."""
    out[V_PLUS, j] = 0.5 * (v + dq_r)
    out[V_MINUS, j] = 0.5 * (v - dq_r)
    out[DDQ_R, j] = ddq_r
    out[FB, j] = fb
    out[W, j] = w
    out[DQ_R, j] = dq_r


@jit
def torque(Y, theta, fb, D, ddq_r, out):  # type: ignore[no-untyped-def]
    """``out = Y theta + D ddq_r + fb`` (``D`` the armature, which has no column in ``Y``: it is known, not
    estimated); True if every entry is finite (a non-finite input reaches it)."""
    finite = True
    for i in range(Y.shape[0]):
        acc = D[i] * ddq_r[i]
        for j in range(Y.shape[1]):
            acc += Y[i, j] * theta[j]
        out[i] = acc + fb[i]
        finite = finite and math.isfinite(out[i])
    return finite


@jit
def adapt(theta, Y, w, dt_gamma, lower, upper):  # type: ignore[no-untyped-def]
    """In place: :math:`\\hat\\theta \\leftarrow \\mathrm{clip}(\\hat\\theta - T\\Gamma Y^T w)` to the box."""
    for j in range(Y.shape[1]):
        acc = 0.0
        for i in range(Y.shape[0]):
            acc += w[i] * Y[i, j]
        theta[j] = min(max(theta[j] - dt_gamma[j] * acc, lower[j]), upper[j])


@jit
def adapt_rate(theta, Y, w, gamma, lower, upper, out):  # type: ignore[no-untyped-def]
    """Continuous time: ``out`` = :math:`\\mathrm{proj}(-\\Gamma Y^T w)`, zero where it leaves the box."""
    for j in range(Y.shape[1]):
        acc = 0.0
        for i in range(Y.shape[0]):
            acc += w[i] * Y[i, j]
        r = -gamma[j] * acc
        out[j] = 0.0 if (theta[j] <= lower[j] and r < 0) or (theta[j] >= upper[j] and r > 0) else r


@jit
def clip_step(x, rate, w, box, out):  # type: ignore[no-untyped-def]
    """``out = clip(x - rate * w, -box, box)`` (a diagonal estimate's sampled update)."""
    for j in range(x.shape[0]):
        out[j] = min(max(x[j] - rate[j] * w[j], -box[j]), box[j])


@jit
def logit(x, lo, up, mu):  # type: ignore[no-untyped-def]
    """The barrier transform of one component, :math:`B(x) = \\ln\\frac{x-a}{A-x} - \\mu` (theory §1)."""
    return math.log(x - lo) - math.log(up - x) - mu


__all__ = [
    "COMPILED",
    "DDQ_R",
    "DQ_R",
    "FB",
    "V_MINUS",
    "V_PLUS",
    "W",
    "adapt",
    "adapt_rate",
    "clip_step",
    "columns",
    "jit",
    "logit",
    "put",
    "table",
    "torque",
]
