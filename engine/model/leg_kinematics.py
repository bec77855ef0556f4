"""Right-leg kinematics in the pelvis frame, vectorised over poses (OpenSim frame, metres, radians).

Two knee models share this code: OpenSim's moving knee (the tibia origin follows the SimmSplines of the
knee angle) and a fixed hinge at a point C of the femur frame, with the tibia's content shifted so that
both agree at full extension. The OpenSim one, with moving and conditional path points, reproduces
OpenSim's own muscle-tendon lengths (checked against the reference table in `models/reference/`); the
hinge one is what the MJCF builds, and the generator uses both to fit the quadriceps insertions.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from engine.model.tables import ModelTables, PathPoint

JOINT_NAMES = ("hip_flexion", "knee_angle", "ankle_angle")
TibiaOrigin = Callable[[np.ndarray], np.ndarray]  # knee angles (P,) -> tibia origin in femur frame (P, 3)


def rot_z(q: np.ndarray) -> np.ndarray:
    """Rotations about +z, (P,) -> (P, 3, 3)."""
    c, s = np.cos(q), np.sin(q)
    out = np.zeros((*np.shape(q), 3, 3))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    out[..., 2, 2] = 1.0
    return out


def opensim_tibia_origin(tables: ModelTables) -> TibiaOrigin:
    tx, ty = tables.splines["knee_tx"], tables.splines["knee_ty"]
    return lambda q: np.stack([tx(q), ty(q), np.zeros_like(q)], axis=-1)


def hinge_tibia_origin(tables: ModelTables, centre: np.ndarray) -> TibiaOrigin:
    """Tibia origin for a hinge at `centre` (femur frame, (3,)), matching OpenSim at knee angle 0."""
    t0 = opensim_tibia_origin(tables)(np.zeros(1))[0]
    return lambda q: centre + np.einsum("pij,j->pi", rot_z(q), t0 - centre)


def fit_knee_centre(tables: ModelTables, angle_range: tuple[float, float]) -> np.ndarray:
    """Least-squares hinge centre C (3,): C + R(q)(T(0) - C) closest to OpenSim's T(q) over the range.

    T(q) - R(q) T(0) = (I - R(q)) C is linear in C.
    """
    q = np.linspace(*angle_range, 61)
    origin = opensim_tibia_origin(tables)
    t = origin(q)[:, :2]
    t0 = origin(np.zeros(1))[0, :2]
    r = rot_z(q)[:, :2, :2]
    lhs = (np.eye(2) - r).reshape(-1, 2)
    rhs = (t - np.einsum("pij,j->pi", r, t0)).reshape(-1)
    centre, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    return np.array([centre[0], centre[1], 0.0])


@dataclass(frozen=True)
class LegFrames:
    """Origins (P, 3) and rotations (P, 3, 3) of the right-leg bodies in the pelvis frame."""

    origin: dict[str, np.ndarray]
    rotation: dict[str, np.ndarray]

    def to_pelvis(self, body: str, local: np.ndarray) -> np.ndarray:
        """Body-frame points (3,) or (P, 3) -> pelvis frame (P, 3)."""
        return self.origin[body] + np.einsum(
            "pij,pj->pi", self.rotation[body], np.broadcast_to(local, self.origin[body].shape)
        )


def leg_frames(tables: ModelTables, pose: np.ndarray, tibia_origin: TibiaOrigin) -> LegFrames:
    """Frames for poses (P, 3) of (hip_flexion, knee_angle, ankle_angle)."""
    hip, knee, ankle = pose[:, 0], pose[:, 1], pose[:, 2]
    n = pose.shape[0]
    j = tables.joints
    origin = {"pelvis": np.zeros((n, 3))}
    rotation = {"pelvis": np.broadcast_to(np.eye(3), (n, 3, 3))}
    origin["femur"] = np.broadcast_to(j["hip_flexion_r"].location, (n, 3))
    rotation["femur"] = rot_z(hip)
    origin["tibia"] = origin["femur"] + np.einsum("pij,pj->pi", rotation["femur"], tibia_origin(knee))
    rotation["tibia"] = rotation["femur"] @ rot_z(knee)
    origin["talus"] = origin["tibia"] + np.einsum("pij,j->pi", rotation["tibia"], j["ankle_angle_r"].location)
    rotation["talus"] = rotation["tibia"] @ rot_z(ankle)
    origin["calcn"] = origin["talus"] + np.einsum("pij,j->pi", rotation["talus"], j["subtalar_r"].location)
    rotation["calcn"] = rotation["talus"]
    return LegFrames(origin, rotation)


def _coordinate_values(pose: np.ndarray, coordinate: str) -> np.ndarray:
    return pose[:, JOINT_NAMES.index(coordinate)]


def point_location(tables: ModelTables, point: PathPoint, pose: np.ndarray) -> np.ndarray:
    """Body-frame location (P, 3) of a path point, moving points evaluated from their splines."""
    if point.kind != "moving":
        return np.broadcast_to(point.location, (pose.shape[0], 3))
    q = _coordinate_values(pose, point.coordinate or "knee_angle")
    x = tables.splines[f"{point.name}_x"](q)
    y = tables.splines[f"{point.name}_y"](q)
    return np.stack([x, y, np.full_like(q, point.location[2])], axis=-1)


def path_length(
    tables: ModelTables,
    points: list[PathPoint],
    pose: np.ndarray,
    tibia_origin: TibiaOrigin,
    honour_conditions: bool = True,
) -> np.ndarray:
    """Muscle-tendon length (P,) along the path points; inactive conditional points are skipped."""
    frames = leg_frames(tables, pose, tibia_origin)
    positions, active = [], []
    for p in points:
        positions.append(frames.to_pelvis(p.body, point_location(tables, p, pose)))
        if p.kind == "conditional" and honour_conditions and p.active_range is not None:
            q = _coordinate_values(pose, p.coordinate or "knee_angle")
            active.append((q >= p.active_range[0]) & (q <= p.active_range[1]))
        else:
            active.append(np.ones(pose.shape[0], dtype=bool))
    length = np.zeros(pose.shape[0])
    previous = positions[0]
    for pos, on in zip(positions[1:], active[1:], strict=True):
        step = np.linalg.norm(pos - previous, axis=-1)
        length += np.where(on, step, 0.0)
        previous = np.where(on[:, None], pos, previous)
    return length


def moment_arms(length_fn: Callable[[np.ndarray], np.ndarray], pose: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """OpenSim-signed moment arms r = -dL/dq (P, 3) by central differences of `length_fn`."""
    out = np.empty(pose.shape)
    for k in range(3):
        dq = np.zeros(3)
        dq[k] = h
        out[:, k] = -(length_fn(pose + dq) - length_fn(pose - dq)) / (2 * h)
    return out
