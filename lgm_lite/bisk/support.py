"""Static support of an annotated Bisk state: does each stacked block's load stand over its support (App. C.2)?

The paper's filter removes "unstable structures toppling" (App. C.2). A physics engine answers that by letting the
state settle (:mod:`lgm_lite.bisk.feasibility`); statics answers it from the annotated poses alone, with no engine
and no tuning of friction or contact stiffness. A rigid block resting on others stands only if the vertical line
through the centre of mass of the load it carries (itself and whatever rests on it) passes through its **support
polygon**: the convex hull of the patches where its bottom face meets the top faces under it. How far inside that
line passes, in block sides, is the state's **support margin** (:func:`support_figures`); a margin near zero is a
structure on the edge of tipping, one that a less steady simulator than ours, or a person looking at it, would call
unstable.

The load passes down from the top (:func:`support_figures`). A block with one support hands it its whole load,
acting where the block's own load acts (exact: the single contact force must pass through that point). A block on
two supports splits its load by the lever rule between the centroids of the two contact patches, so that the two
shares balance about the load's line of action (exact when that line passes between them, its projection onto the
segment otherwise). A block on three or more supports gives each an equal share at its patch's centroid: how such
a block shares its weight is statically indeterminate, and equal shares are an approximation.

The margin reads a state conservatively: it ignores the sideways push of neighbouring blocks, and a block tilted
near 45° has no well-defined bottom face (two of its corners tie for lowest), so its margin there is rough.
"""

from __future__ import annotations

import math

import numpy as np

SUPPORT_GAP = 0.25
"""How far (in block sides) a block's bottom may sit above a top face, or the table, and still count as resting on
it: the data's heights are off by up to about a fifth of a side (a block drawn floating), the gap the filter's *falls*
check forgives (:data:`lgm_lite.bisk.feasibility.DRIFT_TOLERANCE`)."""
UNSUPPORTED = -0.5
"""The margin of a block that rests on nothing within :data:`SUPPORT_GAP`: half a side outside any support."""
NOT_STACKED = 0.5
"""The margin of a state with no block resting on others: a cube on the table has half a side to every edge."""
_UNIT_CUBE = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])


def rotation_matrix(quaternion: np.ndarray) -> np.ndarray:
    """The rotation of a unit quaternion ``(x, y, z, w)``."""
    x, y, z, w = np.asarray(quaternion, float) / np.linalg.norm(quaternion)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])  # fmt: skip


def cube_corners(position: np.ndarray, quaternion: np.ndarray, side: float) -> np.ndarray:
    """The eight corners ``(8, 3)`` of a cube of edge ``side`` at ``position`` turned by ``quaternion``."""
    return np.asarray(position, float) + (_UNIT_CUBE * side) @ rotation_matrix(quaternion).T


def convex_hull(points: np.ndarray) -> np.ndarray:
    """The convex hull of 2-D ``points``, counter-clockwise, without repeated or collinear points (monotone chain)."""
    pts = sorted({(round(float(x), 9), round(float(y), 9)) for x, y in np.asarray(points, float).reshape(-1, 2)})
    if len(pts) <= 2:
        return np.array(pts, float).reshape(-1, 2)

    def turn(o: tuple, a: tuple, b: tuple) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def chain(seq: list) -> list:
        out: list = []
        for p in seq:
            while len(out) >= 2 and turn(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out[:-1]

    return np.array(chain(pts) + chain(pts[::-1]), float)


def clip_convex(subject: np.ndarray, clipper: np.ndarray) -> np.ndarray:
    """The intersection of two convex counter-clockwise polygons (Sutherland-Hodgman clipping), counter-clockwise
    with no repeated corners; empty ``(0, 2)`` when they do not overlap, and fewer than three corners (no area) when
    they only touch."""
    out = [np.asarray(p, float) for p in subject]
    for a, b in zip(clipper, np.roll(clipper, -1, axis=0)):
        points, out = out, []
        inside = [(b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) for p in points]
        for i, p in enumerate(points):
            q, sp, sq = points[(i + 1) % len(points)], inside[i], inside[(i + 1) % len(points)]
            if sp >= 0:
                out.append(p)
            if (sp >= 0) != (sq >= 0):
                out.append(p + sp / (sp - sq) * (q - p))
        if not out:
            break
    return convex_hull(np.array(out, float).reshape(-1, 2)) if out else np.zeros((0, 2))


def polygon_area(polygon: np.ndarray) -> float:
    """The area of a simple polygon (shoelace formula)."""
    if len(polygon) < 3:
        return 0.0
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def polygon_centroid(polygon: np.ndarray) -> np.ndarray:
    """The area centroid of a simple polygon of positive area (the mean of its corners is not: corners crowd)."""
    x, y = polygon[:, 0], polygon[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    return np.array([np.dot(x + x1, cross), np.dot(y + y1, cross)]) / (3.0 * cross.sum())


def load_shares(weight: float, line: np.ndarray, patches: list[np.ndarray]) -> list[tuple[float, np.ndarray]]:
    """How a block's load (``weight`` acting at ``line``) passes to its supports, one ``(share, point)`` per contact
    patch: all of it at ``line`` for one; by the lever rule between the patches' centroids for two; equal shares at
    the centroids for more (the module's docstring)."""
    if len(patches) == 1:
        return [(weight, line)]
    centres = [polygon_centroid(p) for p in patches]
    if len(patches) == 2:
        span = centres[1] - centres[0]
        t = float(np.clip(np.dot(line - centres[0], span) / max(float(np.dot(span, span)), 1e-18), 0.0, 1.0))
        return [(weight * (1 - t), centres[0]), (weight * t, centres[1])]
    return [(weight / len(patches), c) for c in centres]


def inside_margin(point: np.ndarray, polygon: np.ndarray) -> float:
    """How far ``point`` lies inside a convex counter-clockwise ``polygon``: its distance to the nearest edge line
    when inside (>= 0); when outside, minus its largest distance beyond an edge line (< 0); ``-inf`` for a polygon of
    fewer than three corners (no area to stand on)."""
    if len(polygon) < 3:
        return -math.inf
    edges = np.roll(polygon, -1, axis=0) - polygon
    inward = np.stack([-edges[:, 1], edges[:, 0]], axis=1) / np.linalg.norm(edges, axis=1, keepdims=True)
    return float(np.min(np.sum((np.asarray(point, float) - polygon) * inward, axis=1)))


def support_figures(positions: np.ndarray, orientations: np.ndarray, side: float,
                    gap: float = SUPPORT_GAP) -> tuple[float, int]:  # fmt: skip
    """A state's support margin (sides: the smallest over its blocks that rest on others, :data:`NOT_STACKED` when
    none does) and its contact count (how many block-on-block supports it has), from world poses (z up).

    A block whose lowest corner is within ``gap`` sides of the table rests on the table; otherwise it rests on every
    block whose highest corner is within ``gap`` of its lowest and whose top face its bottom face overlaps. Loads
    pass down from the highest block (the module's docstring), and each block's margin is that of its load's line of
    action in the hull of its contact patches. ``gap`` must stay under half a side, so that a block's supports sit
    lower than it and the top-down order hands every load on before its block is weighed."""
    if not 0 <= gap < 0.5:
        raise ValueError(f"support gap={gap!r} sides; expected a number in [0, 0.5)")
    pos = np.asarray(positions, float).reshape(-1, 3)
    corners = [cube_corners(p, q, side) for p, q in zip(pos, np.asarray(orientations, float).reshape(-1, 4))]
    bottoms = [c[np.argsort(c[:, 2])[:4]] for c in corners]
    tops = [c[np.argsort(c[:, 2])[-4:]] for c in corners]
    low = np.array([b[:, 2].min() for b in bottoms])
    high = np.array([t[:, 2].max() for t in tops])
    faces_down = [convex_hull(b[:, :2]) for b in bottoms]
    faces_up = [convex_hull(t[:, :2]) for t in tops]
    on_table = low < gap * side
    supports: dict[int, list[tuple[int, np.ndarray]]] = {}
    for i in np.flatnonzero(~on_table):
        supports[i] = []
        for j in np.flatnonzero(np.abs(low[i] - high) < gap * side):
            patch = clip_convex(faces_down[i], faces_up[j]) if j != i else np.zeros((0, 2))
            if polygon_area(patch) > 1e-6 * side * side:
                supports[i].append((int(j), patch))
    loads: dict[int, list[tuple[float, np.ndarray]]] = {i: [] for i in range(len(pos))}
    margins = []
    for k in sorted(supports, key=lambda i: -pos[i, 2]):  # from the top down
        weight = 1.0 + sum(w for w, _ in loads[k])
        line = (pos[k, :2] + sum(w * at for w, at in loads[k])) / weight
        if not supports[k]:
            margins.append(UNSUPPORTED)
            continue
        hull = convex_hull(np.vstack([patch for _, patch in supports[k]]))
        margins.append(inside_margin(line, hull) / side)
        shares = load_shares(weight, line, [patch for _, patch in supports[k]])
        for (j, _), load in zip(supports[k], shares):
            loads[j].append(load)
    margin = min(margins) if margins else NOT_STACKED
    return round(float(margin), 4), sum(len(s) for s in supports.values())


__all__ = ["NOT_STACKED", "SUPPORT_GAP", "UNSUPPORTED", "clip_convex", "convex_hull", "cube_corners",
           "inside_margin", "load_shares", "polygon_area", "polygon_centroid", "rotation_matrix",
           "support_figures"]  # fmt: skip
