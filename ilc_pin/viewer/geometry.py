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


def frame_points(points: np.ndarray, fov_deg: float = 75.0, margin: float = 1.15) -> CameraView:
    """A camera that sees every point (K, 3) [m]: looking at their centre, from above the
    plane they span when they are (nearly) planar, else from a front-right-above corner."""
    p = np.asarray(points, float)
    p = p[np.isfinite(p).all(axis=1)]
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(p - centre, axis=1).max()), 0.05)
    _, s, vt = np.linalg.svd(p - p.mean(axis=0), full_matrices=False)
    if len(s) == 3 and s[2] < 0.15 * s[0]:
        normal = vt[2] * np.sign(vt[2][2] or 1.0)
        tilt = np.array([0.0, -1.0, 0.0]) if abs(normal[2]) > 0.7 else np.array([0.0, 0.0, 1.0])
        tilt -= normal * (tilt @ normal)
        direction = normal + 0.55 * tilt / np.linalg.norm(tilt)
    else:
        direction = np.array([1.0, -1.4, 0.9])
    direction /= np.linalg.norm(direction)
    distance = margin * radius / np.sin(np.radians(fov_deg) / 2)
    return CameraView(centre, direction * distance)
