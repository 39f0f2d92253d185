"""Analytic surfaces of a synthetic room, with vectorised ray intersection.

Rays come as component rows: origins ``o`` [3, N] and directions ``d`` [3, N] in world
metres (directions need not be unit length: a ray's point is ``o + t * d``), plus
``inv_d`` [3, N] = 1 / d with zeros replaced by tiny values. Row layout keeps every
per-axis operation on one contiguous float32 vector, which is what makes a per-primitive
loop over tens of thousands of rays fast in numpy.

Every primitive answers three questions: where a ray first enters it (``hit_t``), the
outward unit normal at a surface point (``normal_at``) and the point's surface
coordinates in metres for texturing (``uv_at``), measured from the primitive's own lower
corner so that a picture's image starts at its frame. Normals are oriented towards the
viewer later, by the renderer, so the room's walls can be seen from inside.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

# Smallest accepted ray parameter: hits closer than this are the ray's own origin surface.
# Primary directions have length ~1 and shadow directions span the segment to the light,
# so this is ~0.1 mm in either case.
T_EPS = 1e-4

Vec3 = tuple[float, float, float]


class Primitive(Protocol):
    material: str
    name: str

    def hit_t(self, o: np.ndarray, d: np.ndarray, inv_d: np.ndarray) -> np.ndarray:
        """[N] ray parameter of the first entry with t > T_EPS; inf where the ray misses."""
        ...

    def normal_at(self, p: np.ndarray) -> np.ndarray:
        """Surface points [3, M] -> outward unit normals [3, M]."""
        ...

    def uv_at(self, p: np.ndarray) -> np.ndarray:
        """Surface points [3, M] -> texture coordinates in metres [2, M]."""
        ...


def _axis_normals(axis: np.ndarray, sign: np.ndarray) -> np.ndarray:
    """Per-point axis index [M] and sign [M] -> unit normals [3, M] along that axis."""
    n = np.zeros((3, axis.shape[0]), dtype=np.float32)
    n[axis, np.arange(axis.shape[0])] = sign
    return n


def _planar_uv(p: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Points [3, M] on axis-aligned faces with normal axis [M] -> in-plane coordinates [2, M].

    Walls (normal along x or z) get (horizontal, height) so that images stay upright;
    floors and ceilings get (x, z).
    """
    u = np.where(axis == 0, p[2], p[0])
    v = np.where(axis == 1, p[2], p[1])
    return np.stack([u, v])


@dataclass(frozen=True)
class Quad:
    """Axis-aligned rectangle: the plane ``x[axis] = offset`` bounded by ``lo``/``hi`` on the
    other two axes (in increasing axis order), metres."""

    axis: int
    offset: float
    lo: tuple[float, float]
    hi: tuple[float, float]
    material: str
    name: str

    def _others(self) -> tuple[int, int]:
        a, b = [i for i in range(3) if i != self.axis]
        return a, b

    def hit_t(self, o: np.ndarray, d: np.ndarray, inv_d: np.ndarray) -> np.ndarray:
        t = (np.float32(self.offset) - o[self.axis]) * inv_d[self.axis]
        inside = t > T_EPS
        for k, axis in enumerate(self._others()):
            x = o[axis] + t * d[axis]
            inside &= (x >= self.lo[k]) & (x <= self.hi[k])
        return np.where(inside, t, np.float32(np.inf))

    def normal_at(self, p: np.ndarray) -> np.ndarray:
        m = p.shape[1]
        return _axis_normals(np.full(m, self.axis), np.ones(m, dtype=np.float32))

    def uv_at(self, p: np.ndarray) -> np.ndarray:
        corner = np.zeros((3, 1), dtype=np.float32)
        corner[list(self._others()), 0] = self.lo
        return _planar_uv(p - corner, np.full(p.shape[1], self.axis))


@dataclass(frozen=True)
class Box:
    """Axis-aligned solid box between corners ``lo`` and ``hi`` (metres)."""

    lo: Vec3
    hi: Vec3
    material: str
    name: str

    def hit_t(self, o: np.ndarray, d: np.ndarray, inv_d: np.ndarray) -> np.ndarray:
        t_near = np.full(o.shape[1], -np.inf, dtype=np.float32)
        t_far = np.full(o.shape[1], np.inf, dtype=np.float32)
        for axis in range(3):
            t1 = (np.float32(self.lo[axis]) - o[axis]) * inv_d[axis]
            t2 = (np.float32(self.hi[axis]) - o[axis]) * inv_d[axis]
            np.maximum(t_near, np.minimum(t1, t2), out=t_near)
            np.minimum(t_far, np.maximum(t1, t2), out=t_far)
        # Only entries count: rays are never cast from inside furniture.
        hit = (t_near <= t_far) & (t_near > T_EPS)
        return np.where(hit, t_near, np.float32(np.inf))

    def normal_at(self, p: np.ndarray) -> np.ndarray:
        # The face a point lies on is the one whose plane it is closest to.
        lo = np.asarray(self.lo, dtype=np.float32)[:, None]
        hi = np.asarray(self.hi, dtype=np.float32)[:, None]
        gaps = np.concatenate([np.abs(p - lo), np.abs(p - hi)])  # [6, M]
        face = np.argmin(gaps, axis=0)
        return _axis_normals(face % 3, np.where(face < 3, -1.0, 1.0).astype(np.float32))

    def uv_at(self, p: np.ndarray) -> np.ndarray:
        axis = np.argmax(np.abs(self.normal_at(p)), axis=0)
        return _planar_uv(p - np.asarray(self.lo, dtype=np.float32)[:, None], axis)


@dataclass(frozen=True)
class Sphere:
    centre: Vec3
    radius: float
    material: str
    name: str

    def hit_t(self, o: np.ndarray, d: np.ndarray, inv_d: np.ndarray) -> np.ndarray:
        oc = o - np.asarray(self.centre, dtype=np.float32)[:, None]
        a = np.einsum("ij,ij->j", d, d)
        b = np.einsum("ij,ij->j", oc, d)
        c = np.einsum("ij,ij->j", oc, oc) - np.float32(self.radius**2)
        disc = b * b - a * c
        with np.errstate(invalid="ignore"):
            t = (-b - np.sqrt(disc)) / a
        return np.where((disc >= 0) & (t > T_EPS), t, np.float32(np.inf))

    def normal_at(self, p: np.ndarray) -> np.ndarray:
        # Normalised by the actual length, not the radius: float32 hit points are off the
        # surface by ~1e-7 relative, which would leave normals visibly non-unit.
        q = p - np.asarray(self.centre, dtype=np.float32)[:, None]
        return (q / np.linalg.norm(q, axis=0)).astype(np.float32)

    def uv_at(self, p: np.ndarray) -> np.ndarray:
        q = self.normal_at(p)
        r = np.float32(self.radius)
        return np.stack([r * np.arctan2(q[2], q[0]), r * np.arcsin(np.clip(q[1], -1.0, 1.0))])


@dataclass(frozen=True)
class Cylinder:
    """Capped cylinder with a vertical (world y) axis through ``centre_xz``, from ``y_lo`` to
    ``y_hi`` (metres)."""

    centre_xz: tuple[float, float]
    radius: float
    y_lo: float
    y_hi: float
    material: str
    name: str

    def _radial(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return p[0] - np.float32(self.centre_xz[0]), p[2] - np.float32(self.centre_xz[1])

    def hit_t(self, o: np.ndarray, d: np.ndarray, inv_d: np.ndarray) -> np.ndarray:
        ox, oz = self._radial(o)
        a = d[0] * d[0] + d[2] * d[2]
        b = ox * d[0] + oz * d[2]
        c = ox * ox + oz * oz - np.float32(self.radius**2)
        disc = b * b - a * c
        with np.errstate(invalid="ignore", divide="ignore"):
            t_side = (-b - np.sqrt(disc)) / a
        y = o[1] + t_side * d[1]
        side_ok = (disc >= 0) & (a > 0) & (t_side > T_EPS) & (y >= self.y_lo) & (y <= self.y_hi)
        best = np.where(side_ok, t_side, np.float32(np.inf))
        r2 = np.float32(self.radius**2)
        for y_cap in (self.y_lo, self.y_hi):
            t = (np.float32(y_cap) - o[1]) * inv_d[1]
            x, z = ox + t * d[0], oz + t * d[2]
            cap_ok = (t > T_EPS) & (x * x + z * z <= r2)
            best = np.where(cap_ok & (t < best), t, best)
        return best

    def normal_at(self, p: np.ndarray) -> np.ndarray:
        x, z = self._radial(p)
        rho = np.sqrt(x * x + z * z)
        to_cap = np.minimum(np.abs(p[1] - self.y_lo), np.abs(p[1] - self.y_hi))
        on_cap = to_cap < np.abs(rho - self.radius)
        safe = np.maximum(rho, np.float32(1e-12))
        n = np.stack([x / safe, np.zeros_like(x), z / safe])
        cap_sign = np.where(np.abs(p[1] - self.y_hi) < np.abs(p[1] - self.y_lo), 1.0, -1.0).astype(np.float32)
        n[:, on_cap] = 0.0
        n[1, on_cap] = cap_sign[on_cap]
        return n.astype(np.float32)

    def uv_at(self, p: np.ndarray) -> np.ndarray:
        x, z = self._radial(p)
        return np.stack([np.float32(self.radius) * np.arctan2(z, x), p[1]])
