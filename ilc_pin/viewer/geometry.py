"""Camera placement for the replay page (numpy only): where to look from so that the arm
and every path are in view."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraView:
    """target: the point the orbit camera turns around [m]; offset: camera position minus
    target, in world coordinates (z up) [m]."""

    target: np.ndarray
    offset: np.ndarray


def view_direction(path: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Unit vector from the paths towards the camera: across the plane the path points
    (K, 3) span best, from above when that plane is (nearly) horizontal, else from the side
    facing away from the robot's base, raised a little. Ill-defined planes (straight lines,
    one point) fall back to a front-right-above view."""
    p = np.asarray(path, float)
    p = p[np.isfinite(p).all(axis=1)]
    fallback = np.array([1.0, -1.4, 0.9]) / np.linalg.norm([1.0, -1.4, 0.9])
    if len(p) < 3:
        return fallback
    _, s, vt = np.linalg.svd(p - p.mean(axis=0), full_matrices=False)
    if len(s) < 3 or s[1] < 1e-6 or s[1] < 0.05 * s[0]:
        return fallback
    normal = vt[2]
    if abs(normal[2]) > 0.7:  # seen from above, tilted towards -y
        normal = normal * np.sign(normal[2])
        tilt = np.array([0.0, -1.0, 0.0]) - normal * -normal[1]
        d = normal + 0.55 * tilt / np.linalg.norm(tilt)
    else:
        away = p.mean(axis=0) - np.asarray(base, float)
        normal = normal * (np.sign(normal @ away) or 1.0)
        d = normal + np.array([0.0, 0.0, 0.45])
    return d / np.linalg.norm(d)


def frame_points(points: np.ndarray, direction: np.ndarray, fov_deg: float = 75.0,
                 aspect: float = 1.4, margin: float = 1.08) -> CameraView:
    """A camera looking along -direction that sees every point (K, 3) [m], at its closest.

    fov_deg is meshcat's vertical field of view, aspect the expected width / height of the
    window; the points' bounding-box centre is the target.
    """
    p = np.asarray(points, float)
    p = p[np.isfinite(p).all(axis=1)]
    centre = (p.min(axis=0) + p.max(axis=0)) / 2
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    up = np.array([0.0, 0.0, 1.0]) - d * d[2]
    up = up / np.linalg.norm(up) if np.linalg.norm(up) > 1e-6 else np.array([0.0, 1.0, 0.0])
    right = np.cross(d, up)
    rel = p - centre
    depth, u, v = rel @ d, np.abs(rel @ right), np.abs(rel @ up)
    tan_v = np.tan(np.radians(fov_deg) / 2)
    needed = depth + margin * np.maximum(u / (tan_v * aspect), v / tan_v)
    distance = max(float(needed.max()), 0.1)
    return CameraView(centre, d * distance)


def camera_direction(paths: np.ndarray, planar: bool) -> np.ndarray:
    """Unit vector from the scene towards the camera. A planar arm is seen from above
    (`view_direction`); any other arm from the side facing away from its base, raised 30
    degrees, across the plane of its paths when that plane is upright."""
    d = view_direction(paths, np.zeros(3))
    if planar or abs(d[2]) < 0.75:
        return d
    away = np.asarray(paths, float).mean(axis=0)
    away[2] = 0.0
    if np.linalg.norm(away) < 1e-6:
        away = np.array([1.0, -1.0, 0.0])
    away /= np.linalg.norm(away)
    side = np.array([away[0], away[1], np.tan(np.radians(30))])
    return side / np.linalg.norm(side)
