"""Input checks that run before anything is built or simulated, each failure a
:class:`~pinbarrier.errors.PinbarrierError` that names the file, joint, link, value or bound and says
what to do.

* :func:`check_urdf_xml`: the URDF mistakes urdfdom reports only on stderr (a revolute joint without
  ``<limit>``, duplicate names, a NaN limit, two root links), contradictory limits, mimic joints and
  inertias no rigid body has. Limits the URDF leaves at 0 ("not given") are accepted and *stated*:
  the returned notes are turned into :class:`~pinbarrier.errors.PinbarrierWarning` by the loader.
* :func:`check_moves_mass`: every joint of the loaded model moves some mass or inertia.
* :func:`check_run_timing`: a run's duration, period and options (types, whole periods); the other
  arguments of :func:`pinbarrier.track` and :func:`pinbarrier.simulate` are checked in
  :mod:`pinbarrier.run_checks`.
* :func:`check_dt`: the hold time of ``Controller.step``.
* :func:`check_output_path` and :func:`atomic_write`: where a file is going to be written.
"""

from __future__ import annotations

import math
import numbers
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import (
    ConfigError,
    InertiaError,
    JointError,
    NonFiniteError,
    OutputPathError,
    ShapeError,
    URDFError,
)

if TYPE_CHECKING:
    from .robot import Robot

_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


# ================================================================================ URDF files
def _float_attr(el: ET.Element, key: str, where: str) -> float | None:
    """``el``'s attribute ``key`` as a finite float, None if absent; URDFError if not a finite number."""
    text = el.get(key)
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise URDFError(f"{where}: {key}={text!r} is not a number; write a decimal number") from None
    if not math.isfinite(value):
        raise URDFError(f"{where}: {key}={text!r} is not finite; give a finite number or remove the attribute")
    return value


def check_urdf_xml(path: Path, root: ET.Element, locked: Sequence[str] = ()) -> list[str]:
    """Check a parsed URDF's ``<robot>``; returns notes (limits read as "none"), raises on errors.

    Joints in ``locked`` are removed from the model, so their position range and mimic tag do not matter.
    """
    name = path.name
    links = [link.get("name") for link in root.findall("link")]
    for i, link in enumerate(links):
        if link is None:
            raise URDFError(f"{name}: a <link> has no name attribute")
        if link in links[:i]:
            raise URDFError(f"{name}: two <link> elements are named {link!r}; link names must be unique, rename one")
    joints = root.findall("joint")
    seen: dict[str, str] = {}  # child link -> joint
    jnames: list[str] = []
    for joint in joints:
        jname = joint.get("name")
        if jname is None:
            raise URDFError(f"{name}: a <joint> has no name attribute")
        if jname in jnames:
            raise URDFError(f"{name}: two <joint> elements are named {jname!r}; joint names must be unique, rename one")
        jnames.append(jname)
        for tag in ("parent", "child"):
            el = joint.find(tag)
            if el is None or el.get("link") not in links:
                got = None if el is None else el.get("link")
                raise URDFError(f"{name}: joint {jname!r} names {tag} link {got!r}, which is not a <link> of the file")
        child = joint.find("child").get("link")  # type: ignore[union-attr]
        if child in seen:
            raise URDFError(
                f"{name}: link {child!r} is the child of two joints ({seen[child]!r} and {jname!r}); "
                "a URDF is a tree: each link has at most one parent joint"
            )
        seen[str(child)] = jname
    movable = [j.get("name") for j in joints if j.get("type") != "fixed"]
    unknown = [n for n in locked if n not in movable]
    if unknown:
        raise JointError(f"cannot lock unknown joint(s) {unknown} in {name}; joints are {movable}")
    roots = [link for link in links if link not in seen]
    if links and len(roots) != 1:
        if not roots:
            raise URDFError(f"{name}: no root link (every link is some joint's child: the joints form a loop)")
        raise URDFError(
            f"{name}: {len(roots)} root links {roots}: every link but the base must be the child of a joint; "
            "connect the others to the tree with a joint, or remove them"
        )
    notes: list[str] = []
    for el in joints:
        notes += _check_joint(name, el, el.get("name") in locked)
    for el in root.findall("link"):
        notes += _check_inertial(name, el)
    return notes


def _check_joint(file: str, joint: ET.Element, locked: bool) -> list[str]:
    jname, jtype = joint.get("name"), joint.get("type")
    where = f"{file}: joint {jname!r}"
    if jtype not in _JOINT_TYPES:
        raise URDFError(f"{where} has type {jtype!r}; URDF joint types are {list(_JOINT_TYPES)}")
    if jtype == "fixed":
        return []
    axis = joint.find("axis")
    if axis is not None and axis.get("xyz") is not None:
        try:
            xyz = [float(v) for v in str(axis.get("xyz")).split()]
        except ValueError:
            xyz = []
        if len(xyz) != 3 or not all(math.isfinite(v) for v in xyz) or not any(xyz):
            raise URDFError(f"{where}: <axis xyz={axis.get('xyz')!r}> must be 3 finite numbers, not all 0")
    limit = joint.find("limit")
    if limit is None:
        if jtype in ("revolute", "prismatic"):
            raise URDFError(
                f"{where} ({jtype}) has no <limit>: URDF requires one with lower, upper, effort and velocity; "
                f'add <limit lower="..." upper="..." effort="..." velocity="..."/>'
                + (" or make it a continuous joint" if jtype == "revolute" else "")
            )
        values: dict[str, float | None] = {}
    else:
        values = {k: _float_attr(limit, k, f"{where} <limit>") for k in ("lower", "upper", "effort", "velocity")}
    notes: list[str] = []
    mimic = joint.find("mimic")
    if mimic is not None and not locked:
        # stated, not refused: the full model stays loadable (e.g. to compare with a locked one)
        notes.append(
            f"{where} mimics joint {mimic.get('joint')!r} (multiplier {mimic.get('multiplier', '1')}, "
            f"offset {mimic.get('offset', '0')}) in the URDF, but is controlled as an independent joint; "
            f"lock it if the mechanism couples them (locked_joints=[{jname!r}], or --lock {jname})"
        )
    if jtype in ("revolute", "prismatic") and not locked:
        lo, up = values.get("lower") or 0.0, values.get("upper") or 0.0
        if lo > up:
            raise URDFError(
                f"{where}: <limit lower={lo:g} upper={up:g}> has lower above upper; swap them, or lock the joint"
            )
        if lo == up:
            notes.append(
                f"{where}: <limit> gives lower = upper = {lo:g}, no position range: the joint is treated as "
                "unbounded in position (no position barrier); give the URDF a range, pass bounds=, or lock it"
            )
    for key, meaning in (("velocity", "no velocity barrier"), ("effort", "torques are not saturated")):
        v = values.get(key)
        if v is not None and v < 0:
            raise URDFError(f"{where}: <limit {key}={v:g}> is negative; a {key} limit must be > 0 (or 0 for none)")
        if not v and not locked:
            said = "is missing" if v is None else "is 0"
            notes.append(f"{where}: <limit {key}> {said}, read as no {key} limit ({meaning})")
    return notes


def _check_inertial(file: str, link: ET.Element) -> list[str]:
    inertial = link.find("inertial")
    if inertial is None:
        return []
    where = f"{file}: link {link.get('name')!r}"
    mass_el = inertial.find("mass")
    mass = 0.0 if mass_el is None else (_float_attr(mass_el, "value", f"{where} <mass>") or 0.0)
    if mass < 0:
        raise InertiaError(f"{where} has mass {mass:g} kg; a mass must be >= 0: fix <mass value=...>")
    inertia_el = inertial.find("inertia")
    if inertia_el is None:
        return []
    c = {k: _float_attr(inertia_el, k, f"{where} <inertia>") or 0.0 for k in _INERTIA_KEYS}
    inertia = np.array([[c["ixx"], c["ixy"], c["ixz"]], [c["ixy"], c["iyy"], c["iyz"]], [c["ixz"], c["iyz"], c["izz"]]])
    return check_rotational_inertia(inertia, where)


TRIANGLE_TOLERANCE = 0.1
"""A triangle-inequality excess up to this fraction of the principal moments' sum is accepted with a
note, beyond it refused. Shipped arm URDFs are not exact: pybullet_data's xarm6 exceeds it by 0.37 %
(``link2``) and 7.2 % (``link3``), every other serial arm of example-robot-data and pybullet_data
by less than 1e-6 (tests/test_all_arms.py::test_triangle_inequality_tolerance_admits_shipped_arms)."""


def check_rotational_inertia(inertia: np.ndarray, where: str) -> list[str]:
    """A rotational inertia about the centre of mass: symmetric positive semi-definite, and its
    principal moments satisfy the triangle inequality :math:`I_3 \\le I_1 + I_2` (true of every mass
    distribution, since :math:`I_1 + I_2 - I_3 = 2\\int z'^2 dm \\ge 0` in principal axes).
    Returns a note for a small excess (:data:`TRIANGLE_TOLERANCE`), raises InertiaError otherwise."""
    moments = np.linalg.eigvalsh(inertia)
    trace = max(float(np.abs(moments).sum()), 1e-300)
    shown = ", ".join(f"{m:.6g}" for m in moments)
    if moments[0] < -1e-6 * trace:
        raise InertiaError(
            f"{where}: inertia tensor is not positive semi-definite (principal moments {shown} kg m^2); "
            "fix ixx..izz (the off-diagonal terms are usually too large or of the wrong sign)"
        )
    excess = moments[2] - moments[0] - moments[1]
    if excess > TRIANGLE_TOLERANCE * trace:
        raise InertiaError(
            f"{where}: principal moments ({shown} kg m^2) break the triangle inequality "
            f"{moments[2]:.6g} <= {moments[0]:.6g} + {moments[1]:.6g}: no rigid body has this inertia; fix ixx..izz"
        )
    if excess > 1e-6 * trace:
        return [
            f"{where}: principal moments ({shown} kg m^2) break the triangle inequality by "
            f"{100 * excess / trace:.2g} % of their sum (rounding in the URDF?); accepted as given"
        ]
    return []


def check_moves_mass(robot: Robot) -> None:
    """Every joint moves some mass or inertia: :math:`M(q)` positive definite at the neutral
    configuration (else the controller's gains, scaled by :math:`M^{-1}`, are NaN)."""
    M = robot.mass_matrix(robot.neutral())
    scale = max(float(np.abs(np.diag(M)).max()), 1e-300)
    for j in range(robot.nv):
        if not M[j, j] > 1e-12 * scale:
            raise InertiaError(
                f"{robot.name}: joint {robot.joint_names[j]!r} moves no mass or inertia (M[{j},{j}] = {M[j, j]:.3g} "
                f"at the neutral configuration): the links after it ({_links_after(robot, j + 1)}) are massless "
                "about its axis in the URDF; give them an <inertial> with mass > 0, or lock the joint"
            )
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        w, v = np.linalg.eigh(M)
        j = int(np.argmax(np.abs(v[:, 0])))
        raise InertiaError(
            f"{robot.name}: the mass matrix is singular at the neutral configuration (smallest eigenvalue "
            f"{w[0]:.3g}, mostly joint {robot.joint_names[j]!r}); check the <inertial> of the links after it"
        ) from None


def _links_after(robot: Robot, joint_id: int) -> str:
    import pinocchio as pin

    names = [f.name for f in robot.model.frames if f.type == pin.FrameType.BODY and f.parentJoint >= joint_id]
    return ", ".join(repr(n) for n in names[:4]) + (", ..." if len(names) > 4 else "") or "none"


def check_path_argument(path: Any, what: str) -> Path:
    """``path`` as a Path, or a URDFError if it is not a str / os.PathLike."""
    if not isinstance(path, str | os.PathLike):
        raise URDFError(
            f"{what} needs a path to a .urdf file (str or pathlib.Path), got {type(path).__name__} {path!r}"
        )
    return Path(path)


def check_joint_names(names: Any, what: str = "locked_joints") -> tuple[str, ...]:
    """A sequence of joint names as a tuple; JointError for None, a bare string or non-strings."""
    if isinstance(names, str) or names is None or not isinstance(names, Sequence | set | frozenset):
        raise JointError(
            f"{what} must be a list of joint names, got {type(names).__name__} {names!r}; "
            "e.g. ('panda_finger_joint1',), or () to lock nothing"
        )
    out = tuple(names)
    bad = [n for n in out if not isinstance(n, str)]
    if bad:
        raise JointError(f"{what} must contain joint names (strings), got {bad!r}")
    return out


# ================================================================================ numbers
def check_number(value: Any, what: str) -> float:
    """``value`` as a float, or a ConfigError naming ``what`` (strings, None and bools are refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        if isinstance(value, np.ndarray) and value.shape == () and np.issubdtype(value.dtype, np.number):
            return float(value)
        raise ConfigError(f"{what} must be a number, got {type(value).__name__} {value!r}")
    return float(value)


def check_vector(value: Any, n: int, what: str, names: Sequence[str] | None = None) -> np.ndarray:
    """``value`` as a finite float vector of length ``n``; ShapeError / NonFiniteError / ConfigError naming it."""
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{what} must be {n} numbers, got {value!r}") from None
    if v.shape != (n,):
        raise ShapeError(f"{what} must have shape ({n},), got {v.shape}")
    if not np.isfinite(v).all():
        i = int(np.flatnonzero(~np.isfinite(v))[0])
        at = f"joint {names[i]!r}" if names is not None else f"index {i}"
        raise NonFiniteError(f"{what} is {v[i]} at {at}: {v}")
    return v


def check_dt(dt: Any, who: str) -> float:
    """The hold time of one ``Controller.step``: a finite number > 0 (before the estimate moves)."""
    value = check_number(dt, f"{who}: step dt")
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{who}: step dt must be a finite number of seconds > 0, got {dt!r}; pass the sample period")
    return value


# ================================================================================ a run's timing
def check_run_timing(
    duration: Any, control_period: Any, substeps: Any, noise: Any, seed: Any = None, saturate: Any = True
) -> tuple[float, float]:
    """Types and values of a run's timing and options (:class:`pinbarrier.simulation.RunConfig`):
    ``(duration, control_period)`` as floats."""
    T = check_number(control_period, "control_period")
    D = check_number(duration, "duration")
    if not (math.isfinite(D) and D > 0):
        raise ConfigError(f"duration must be finite and > 0, got {duration}")
    if not (math.isfinite(T) and 0 < T <= D):
        raise ConfigError(f"control_period must be in (0, duration], got {control_period}")
    steps = D / T
    if abs(steps - round(steps)) > 1e-6:
        k = math.floor(steps)
        raise ConfigError(
            f"duration {D:g} s is not a whole number of control periods ({T:g} s): {steps:.6g} periods; "
            f"the run would be rounded to {round(steps) * T:g} s: pass {k * T:g} or {(k + 1) * T:g}"
        )
    if isinstance(substeps, bool) or not isinstance(substeps, numbers.Integral) or int(substeps) < 1:
        raise ConfigError(f"substeps must be a whole number >= 1 (RK4 steps per control period), got {substeps!r}")
    nz = check_number(noise, "noise")
    if not (math.isfinite(nz) and nz >= 0):
        raise ConfigError(f"noise must be finite and >= 0, got {noise}")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, numbers.Integral)):
        raise ConfigError(f"seed must be a whole number or None, got {type(seed).__name__} {seed!r}")
    if not isinstance(saturate, bool | np.bool_):
        raise ConfigError(f"saturate must be True or False, got {type(saturate).__name__} {saturate!r}")
    return D, T


# ================================================================================ output files
def check_output_path(path: str | Path, kind: str = "file", what: str = "output", example: str = "run.npz") -> Path:
    """Raise OutputPathError now, not after the run, if ``path`` cannot be written.

    ``kind="file"``: a file (must not be a folder); ``kind="dir"``: a folder (must not be a file).
    Missing parent folders are fine if they can be created: the nearest existing one must be a
    writable folder.
    """
    path = Path(path).expanduser()
    if kind == "file" and path.is_dir():
        raise OutputPathError(f"{what} {path} is a folder; give a file name (e.g. {path / example})")
    if kind == "dir" and path.exists() and not path.is_dir():
        raise OutputPathError(f"{what} {path} is a file, a folder is needed; remove it or choose another name")
    target = path if kind == "dir" and path.is_dir() else path.parent
    ancestor = target
    while not ancestor.exists():
        if ancestor.parent == ancestor:
            break
        ancestor = ancestor.parent
    if ancestor.exists() and not ancestor.is_dir():
        raise OutputPathError(f"{what} {path}: {ancestor} is a file, so no folder can be made under it")
    if ancestor.is_dir():
        try:  # a real probe: permission bits do not tell for root, read-only mounts or /proc
            with tempfile.NamedTemporaryFile(dir=ancestor, prefix=".pinbarrier-probe-"):
                pass
        except OSError as exc:
            raise OutputPathError(
                f"{what} {path}: cannot write in {ancestor} ({exc.strerror}); choose another place"
            ) from None
    if kind == "file" and path.exists() and not os.access(path, os.W_OK):
        raise OutputPathError(f"{what} {path} exists and is not writable; choose another name")
    return path


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> Path:
    """``write(tmp)`` then rename onto ``path``; nothing half-written under ``path``, no temporary left.

    The temporary keeps ``path``'s suffix last (``run.tmp.png``) for writers that pick a format from it.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        write(tmp)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
