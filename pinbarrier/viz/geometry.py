"""The robot's display geometry: visual and collision models reduced like its dynamics, and what the camera frames."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import VizError
from ..robot import Robot

FloatArray = NDArray[np.float64]


@dataclass
class RobotGeometry:
    """Kinematic model and geometry of a robot for display, consistent with ``robot.model``."""

    model: pin.Model
    visual: pin.GeometryModel
    collision: pin.GeometryModel
    notes: list[str] = field(default_factory=list)


def robot_geometry(robot: Robot) -> RobotGeometry:
    """Visual and collision geometry of ``robot``, reduced like its model when joints are locked."""
    if robot.urdf_path is None:
        raise VizError(f"robot {robot.name!r} has no URDF path: geometry cannot be loaded")
    urdf = str(robot.urdf_path)
    dirs = [str(p) for p in robot.package_dirs]
    try:
        full = pin.buildModelFromUrdf(urdf)
        visual = pin.buildGeomFromUrdf(full, urdf, pin.GeometryType.VISUAL, package_dirs=dirs)
        collision = pin.buildGeomFromUrdf(full, urdf, pin.GeometryType.COLLISION, package_dirs=dirs)
    except Exception as exc:  # Pinocchio raises ValueError/RuntimeError for a missing mesh
        raise VizError(f"cannot load the geometry of {urdf} (package dirs {dirs}): {exc}") from exc
    model = full
    if robot.locked_joints:
        ids = [full.getJointId(n) for n in robot.locked_joints]
        q_ref = np.clip(pin.neutral(full), full.lowerPositionLimit, full.upperPositionLimit)
        model, (visual, collision) = pin.buildReducedModel(full, [visual, collision], ids, q_ref)
    if list(model.names) != list(robot.model.names):
        raise VizError(f"display model joints {list(model.names)} differ from the robot's {list(robot.model.names)}")
    return RobotGeometry(model, visual, collision)


def end_effector_frame(model: pin.Model) -> int:
    """The frame on the last joint farthest from that joint's origin (a TCP or tool frame when there is one)."""
    last = model.njoints - 1
    best, best_d = model.getFrameId(model.names[last]), -1.0
    for fid, frame in enumerate(model.frames):
        if frame.parentJoint == last:
            d = float(np.linalg.norm(frame.placement.translation))
            if d >= best_d - 1e-12:  # ties: the body frame, listed after its joint frame
                best, best_d = fid, d
    return best


def has_collada(geom: pin.GeometryModel) -> bool:
    """True when some geometry is a Collada file (meshcat keeps its own materials: it cannot be made translucent)."""
    return any(g.meshPath.lower().endswith(".dae") for g in geom.geometryObjects)


def _local_corners(geom: pin.GeometryModel) -> list[FloatArray | None]:
    """The 8 corners (3x8) of each geometry's local bounding box, or None when coal cannot bound it."""
    out: list[FloatArray | None] = []
    for g in geom.geometryObjects:
        try:
            g.geometry.computeLocalAABB()
            lo, hi = np.asarray(g.geometry.aabb_local.min_), np.asarray(g.geometry.aabb_local.max_)
        except Exception:  # a geometry type without a local AABB: its placement origin stands in for it
            out.append(None)
            continue
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            out.append(None)
            continue
        out.append(np.array([[(hi if (k >> a) & 1 else lo)[a] for k in range(8)] for a in range(3)]))
    return out


def geometry_points(model: pin.Model, geom: pin.GeometryModel, configurations: Iterable[FloatArray]) -> FloatArray:
    """Points (N x 3, world frame) that every geometry of ``geom`` lies within, at every configuration.

    Each geometry's local box (coal's ``aabb_local``, the mesh already scaled) gives its 8 corners
    placed at the geometry's pose; a geometry coal cannot bound counts by its origin; every joint
    origin is added, for a robot with few or no geometries.
    """
    data, gdata = model.createData(), pin.GeometryData(geom)
    corners = _local_corners(geom)
    pts: list[FloatArray] = []
    for q in configurations:
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, geom, gdata)
        for k, c in enumerate(corners):
            M = gdata.oMg[k]
            pts.append((M.translation[:, None] if c is None else M.rotation @ c + M.translation[:, None]).T)
        pts.append(np.array([data.oMi[j].translation for j in range(model.njoints)]))
    if not pts:
        raise VizError("no configuration to frame: the result has no samples")
    return np.vstack(pts)


def bounding_box(
    model: pin.Model, geom: pin.GeometryModel, configurations: Iterable[FloatArray]
) -> tuple[FloatArray, FloatArray]:
    """Axis-aligned box (lower, upper corner) holding every geometry of ``geom`` at every configuration."""
    pts = geometry_points(model, geom, configurations)
    return pts.min(axis=0), pts.max(axis=0)
