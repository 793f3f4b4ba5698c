"""Plain geometry for the replay (numpy only): path tubes, colours, camera placement.

WebGL draws lines one pixel wide whatever their `linewidth`, so paths are drawn as thin
tubes (triangle meshes) that stay visible at any zoom.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Colours, RGB in [0, 1]: reference (and ghost arm) green; traces from red (first chosen
#: iteration) to blue (last).
REFERENCE_RGB = (0.10, 0.62, 0.20)
FIRST_RGB = (0.86, 0.16, 0.12)
LAST_RGB = (0.17, 0.20, 0.62)


def trace_colors(n: int) -> list[tuple[float, float, float]]:
    """n colours from FIRST_RGB to LAST_RGB (through orange/purple tones)."""
    if n == 1:
        return [LAST_RGB]
    w = np.linspace(0.0, 1.0, n)[:, None]
    return [tuple(map(float, c)) for c in (1 - w) * np.array(FIRST_RGB) + w * np.array(LAST_RGB)]


def rgb_int(rgb: tuple[float, ...]) -> int:
    """(r, g, b) in [0, 1] -> 0xRRGGBB, the form meshcat materials take."""
    r, g, b = (int(round(255 * min(max(c, 0.0), 1.0))) for c in rgb[:3])
    return (r << 16) + (g << 8) + b


def tube(points: np.ndarray, radius: float, sides: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """A tube of `radius` [m] around a polyline points (P, 3) [m].

    Returns (vertices (P' * sides, 3), faces (2 sides (P' - 1), 3) int), P' the points left
    after dropping repeats; fewer than two distinct points give empty arrays.
    """
    p = np.asarray(points, float)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) > 1:
        keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-9])
        p = p[keep]
    if len(p) < 2:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.uint32)
    tangents = np.gradient(p, axis=0)
    forward = np.vstack([np.diff(p, axis=0), p[-1:] - p[-2:-1]])
    flat = np.linalg.norm(tangents, axis=1) < 1e-12  # a turning point of an out-and-back path
    tangents[flat] = forward[flat]
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    rings = []
    normal = _perpendicular(tangents[0])
    angles = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    for point, tangent in zip(p, tangents):
        normal = normal - tangent * (normal @ tangent)  # parallel transport: no twisting
        normal /= np.linalg.norm(normal)
        binormal = np.cross(tangent, normal)
        rings.append(point + radius * (np.outer(np.cos(angles), normal)
                                       + np.outer(np.sin(angles), binormal)))
    faces = []
    for i in range(len(p) - 1):
        for j in range(sides):
            a, b = i * sides + j, i * sides + (j + 1) % sides
            faces += [(a, b, a + sides), (b, b + sides, a + sides)]
    return np.vstack(rings), np.array(faces, dtype=np.uint32)


def _perpendicular(v: np.ndarray) -> np.ndarray:
    helper = np.array([0.0, 0.0, 1.0]) if abs(v[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    n = np.cross(v, helper)
    return n / np.linalg.norm(n)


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
