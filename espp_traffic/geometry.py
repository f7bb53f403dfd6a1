"""Oriented bounding boxes: corners, overlap (separating axis test), distance.

The collision verdict of every run uses these functions, between the ego and
every vehicle in sensor range at every control step.

:func:`overlap` runs its separating axis test in a compiled kernel
(:func:`sat_overlap`, :func:`espp_traffic.kernels.kernel`); :func:`distance` its
32 point-to-edge tests (:func:`distance_candidates`) and takes the final
``math.hypot`` in Python over the few pairs that can be the smallest. Both give the
plain implementations' answers bit for bit (:func:`overlap_reference`,
:func:`distance_reference`; ``tests/test_geometry.py`` compares them on randomised
boxes, exactly): the kernels repeat their operations in their order (no fastmath),
and the one operation whose compiled rounding may differ, ``hypot``, stays in Python.
``ESPP_TRAFFIC_KERNELS=reference`` makes both the plain ones.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from espp_traffic.kernels import compiled_kernels, kernel

#: read once at import: ``ESPP_TRAFFIC_KERNELS=reference`` makes overlap and distance plain
_COMPILED = compiled_kernels()

#: a pair whose squared distance is within this relative band of the smallest one is
#: measured with ``math.hypot`` (both roundings are below 1e-15 relative: ample room)
CANDIDATE_BAND = 1e-9


class Box(NamedTuple):
    """A rectangle: centre, heading (rad, CCW from +x), length along the heading, width.

    Immutable; a named tuple rather than a frozen dataclass because the closed loop
    builds one per vehicle in range and control step (a quarter of the cost).
    """

    x_m: float
    y_m: float
    heading_rad: float
    length_m: float
    width_m: float

    def corners(self) -> tuple[tuple[float, float], ...]:
        """Corners counter-clockwise from front-left."""
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        hl, hw = 0.5 * self.length_m, 0.5 * self.width_m
        pts = ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))
        return tuple((self.x_m + c * a - s * b, self.y_m + s * a + c * b) for a, b in pts)

    def y_extent(self) -> tuple[float, float]:
        """The lowest and highest ``y`` of the corners (closed form, no corner list)."""
        half = 0.5 * (
            self.length_m * abs(math.sin(self.heading_rad))
            + self.width_m * abs(math.cos(self.heading_rad))
        )
        return self.y_m - half, self.y_m + half

    @property
    def circumradius_m(self) -> float:
        return 0.5 * math.hypot(self.length_m, self.width_m)


def _axes(box: Box) -> tuple[tuple[float, float], tuple[float, float]]:
    c, s = math.cos(box.heading_rad), math.sin(box.heading_rad)
    return (c, s), (-s, c)


def overlap(a: Box, b: Box) -> bool:
    """True when the two rectangles share area or touch (separating axis theorem).

    The axis test runs in the compiled :func:`sat_overlap` (the same comparisons of the
    same values: the same answer as :func:`overlap_reference`).
    """
    dx, dy = b.x_m - a.x_m, b.y_m - a.y_m
    if dx * dx + dy * dy > (a.circumradius_m + b.circumradius_m) ** 2:
        return False
    if not _COMPILED:
        return _sat_reference(a, b)
    return sat_overlap(
        a.x_m, a.y_m, a.heading_rad, a.length_m, a.width_m,
        b.x_m, b.y_m, b.heading_rad, b.length_m, b.width_m,
    )  # fmt: skip


def overlap_reference(a: Box, b: Box) -> bool:
    """:func:`overlap` in plain Python."""
    dx, dy = b.x_m - a.x_m, b.y_m - a.y_m
    if dx * dx + dy * dy > (a.circumradius_m + b.circumradius_m) ** 2:
        return False
    return _sat_reference(a, b)


def _sat_reference(a: Box, b: Box) -> bool:
    """The separating axis test of two boxes (plain Python)."""
    ca, cb = a.corners(), b.corners()
    for ax, ay in (*_axes(a), *_axes(b)):
        pa = [px * ax + py * ay for px, py in ca]
        pb = [px * ax + py * ay for px, py in cb]
        if max(pa) < min(pb) or max(pb) < min(pa):
            return False
    return True


def _point_segment(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    ux, uy = bx - ax, by - ay
    den = ux * ux + uy * uy
    t = 0.0 if den == 0.0 else max(0.0, min(1.0, ((px - ax) * ux + (py - ay) * uy) / den))
    return math.hypot(px - ax - t * ux, py - ay - t * uy)


def distance_reference(a: Box, b: Box) -> float:
    """Smallest distance between the two rectangles (0 when they overlap): plain Python."""
    if overlap_reference(a, b):
        return 0.0
    ca, cb = a.corners(), b.corners()
    best = math.inf
    for pts, other in ((ca, cb), (cb, ca)):
        for px, py in pts:
            for i in range(4):
                ax, ay = other[i]
                bx, by = other[(i + 1) % 4]
                best = min(best, _point_segment(px, py, ax, ay, bx, by))
    return best


@kernel
def _corners(x: float, y: float, h: float, length: float, width: float, out: np.ndarray) -> None:
    """:meth:`Box.corners` into ``out`` (4 x 2), the same operations in the same order."""
    c = math.cos(h)
    s = math.sin(h)
    hl = 0.5 * length
    hw = 0.5 * width
    for j in range(4):
        pa = hl if j == 0 or j == 3 else -hl
        pb = hw if j < 2 else -hw
        out[j, 0] = x + c * pa - s * pb
        out[j, 1] = y + s * pa + c * pb


@kernel
def _separated(ca: np.ndarray, cb: np.ndarray, ah: float, bh: float) -> bool:
    """Whether an axis of either box separates the corners ``ca`` and ``cb``."""
    for box in range(2):
        h = ah if box == 0 else bh
        c = math.cos(h)
        s = math.sin(h)
        for axis in range(2):
            if axis == 0:
                ux, uy = c, s
            else:
                ux, uy = -s, c
            # max() and min() of a list, as Python takes them (the first, then any larger)
            amax = amin = ca[0, 0] * ux + ca[0, 1] * uy
            bmax = bmin = cb[0, 0] * ux + cb[0, 1] * uy
            for j in range(1, 4):
                qa = ca[j, 0] * ux + ca[j, 1] * uy
                qb = cb[j, 0] * ux + cb[j, 1] * uy
                if qa > amax:
                    amax = qa
                if qa < amin:
                    amin = qa
                if qb > bmax:
                    bmax = qb
                if qb < bmin:
                    bmin = qb
            if amax < bmin or bmax < amin:
                return True
    return False


@kernel
def sat_overlap(
    ax: float,
    ay: float,
    ah: float,
    al: float,
    aw: float,
    bx: float,
    by: float,
    bh: float,
    bl: float,
    bw: float,
) -> bool:
    """The separating axis test of :func:`overlap` (after its screen), compiled."""
    ca = np.empty((4, 2))
    cb = np.empty((4, 2))
    _corners(ax, ay, ah, al, aw, ca)
    _corners(bx, by, bh, bl, bw, cb)
    return not _separated(ca, cb, ah, bh)


@kernel
def distance_candidates(
    ax: float,
    ay: float,
    ah: float,
    al: float,
    aw: float,
    bx: float,
    by: float,
    bh: float,
    bl: float,
    bw: float,
    axis_test: bool,
    out: np.ndarray,
) -> int:
    """The separating-axis test and the 32 point-to-edge offsets of two boxes, compiled.

    The boxes are ``(x, y, heading, length, width)`` of ``a`` and ``b``. With
    ``axis_test`` (the caller's circumradius screen of :func:`overlap` did not rule
    an overlap out), -1 when the axis test of :func:`overlap` finds them overlapping.
    Otherwise the number ``n`` of point-to-edge offsets ``(e_x, e_y)`` written to
    ``out[:n]`` whose squared length is within :data:`CANDIDATE_BAND` of the
    smallest. Corners, projections and offsets are computed with the operations of
    :meth:`Box.corners`, :func:`overlap` and :func:`_point_segment` in their order,
    so ``min(math.hypot(*e))`` over the ``n`` offsets is :func:`distance_reference`'s
    value exactly.
    """
    ca = np.empty((4, 2))
    cb = np.empty((4, 2))
    _corners(ax, ay, ah, al, aw, ca)
    _corners(bx, by, bh, bl, bw, cb)
    if axis_test and not _separated(ca, cb, ah, bh):
        return -1
    e = np.empty((32, 3))
    best = math.inf
    m = 0
    for side in range(2):
        for p in range(4):
            if side == 0:
                px, py = ca[p, 0], ca[p, 1]
            else:
                px, py = cb[p, 0], cb[p, 1]
            for i in range(4):
                j = (i + 1) % 4
                if side == 0:
                    sx, sy, tx, ty = cb[i, 0], cb[i, 1], cb[j, 0], cb[j, 1]
                else:
                    sx, sy, tx, ty = ca[i, 0], ca[i, 1], ca[j, 0], ca[j, 1]
                ux = tx - sx
                uy = ty - sy
                den = ux * ux + uy * uy
                if den == 0.0:
                    t = 0.0
                else:
                    t = ((px - sx) * ux + (py - sy) * uy) / den
                    if not t < 1.0:  # min(1.0, t)
                        t = 1.0
                    if not t > 0.0:  # max(0.0, min(...))
                        t = 0.0
                ex = px - sx - t * ux
                ey = py - sy - t * uy
                d2 = ex * ex + ey * ey
                e[m, 0] = ex
                e[m, 1] = ey
                e[m, 2] = d2
                if d2 < best:
                    best = d2
                m += 1
    limit = best + best * CANDIDATE_BAND + 1e-300
    n = 0
    for q in range(32):
        if e[q, 2] <= limit:
            out[n, 0] = e[q, 0]
            out[n, 1] = e[q, 1]
            n += 1
    return n


_OFFSETS = np.empty((32, 2))


def distance(a: Box, b: Box) -> float:
    """Smallest distance between the two rectangles (0 when they overlap).

    :func:`distance_reference`'s value bit for bit, through :func:`distance_candidates`
    (the plain function itself with ``ESPP_TRAFFIC_KERNELS=reference``).
    """
    if not _COMPILED:
        return distance_reference(a, b)
    dx, dy = b.x_m - a.x_m, b.y_m - a.y_m
    out = _OFFSETS
    n = distance_candidates(
        a.x_m, a.y_m, a.heading_rad, a.length_m, a.width_m,
        b.x_m, b.y_m, b.heading_rad, b.length_m, b.width_m,
        # overlap's circumradius screen, as there: past it no axis test is needed
        not dx * dx + dy * dy > (a.circumradius_m + b.circumradius_m) ** 2,
        out,
    )  # fmt: skip
    if n < 0:
        return 0.0
    if n == 0:  # no finite offset (not a number in a coordinate), as the plain loop's start
        return math.inf
    hypot = math.hypot
    return min([hypot(out[q, 0], out[q, 1]) for q in range(n)])


def centre_offset_m(lf_m: float, lr_m: float) -> float:
    """Signed distance from the CG forward to the geometric centre.

    The body is taken as symmetric about the mid-point of the axles (equal
    front and rear overhangs), so the centre lies ``(l_f - l_r) / 2`` ahead of
    the CG (behind it when ``l_r > l_f``, as for the paper's sedan).
    """
    return 0.5 * (lf_m - lr_m)


def body_box(
    x_cg_m: float,
    y_cg_m: float,
    heading_rad: float,
    lf_m: float,
    lr_m: float,
    length_m: float,
    width_m: float,
) -> Box:
    """The body rectangle of a vehicle whose CG is at ``(x_cg_m, y_cg_m)``."""
    off = centre_offset_m(lf_m, lr_m)
    return Box(
        x_cg_m + off * math.cos(heading_rad),
        y_cg_m + off * math.sin(heading_rad),
        heading_rad,
        length_m,
        width_m,
    )
