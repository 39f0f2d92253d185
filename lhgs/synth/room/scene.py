"""A synthetic room: its surfaces, their materials and its lights."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lhgs.synth.room.primitives import Primitive, Quad, Vec3
from lhgs.synth.room.textures import RGB, Texture


@dataclass(frozen=True)
class Material:
    """Lambertian surface. ``albedo`` is linear diffuse reflectance, multiplied by the
    texture where there is one; ``emission`` is emitted linear radiance (lamps, windows)."""

    albedo: RGB
    texture: Texture | None = None
    emission: RGB = (0.0, 0.0, 0.0)

    @property
    def emissive(self) -> bool:
        return any(e > 0 for e in self.emission)


@dataclass(frozen=True)
class AreaLight:
    """A rectangular Lambertian emitter lying on ``quad``, emitting to the side
    ``facing`` (+1 or -1) of the quad's axis. The quad must also be a scene primitive
    with an emissive material, so that the camera sees the light it is lit by."""

    quad: Quad
    facing: float
    radiance: RGB

    @property
    def normal(self) -> np.ndarray:
        """[3] unit emitting direction."""
        n = np.zeros(3, dtype=np.float32)
        n[self.quad.axis] = self.facing
        return n

    @property
    def area_m2(self) -> float:
        return float((self.quad.hi[0] - self.quad.lo[0]) * (self.quad.hi[1] - self.quad.lo[1]))

    def point(self, s: float, t: float) -> np.ndarray:
        """[3] the point at fractions (s, t) in [0, 1]^2 across the rectangle."""
        a, b = [i for i in range(3) if i != self.quad.axis]
        p = np.zeros(3, dtype=np.float32)
        p[self.quad.axis] = self.quad.offset
        p[a] = self.quad.lo[0] + s * (self.quad.hi[0] - self.quad.lo[0])
        p[b] = self.quad.lo[1] + t * (self.quad.hi[1] - self.quad.lo[1])
        return p


@dataclass(frozen=True)
class Scene:
    """A closed room spanning [0, room_size_m] on each world axis (y up, metres).

    ``shell`` holds the floor, ceiling and walls (one object each, seen from inside; they
    never shadow anything inside the room), ``objects`` everything in it. Object ids in
    renders index ``primitives`` = shell + objects.
    """

    name: str
    room_size_m: Vec3
    shell: tuple[Quad, ...]
    objects: tuple[Primitive, ...]
    materials: dict[str, Material]
    lights: tuple[AreaLight, ...]
    sweep_centre_m: Vec3
    sweep_radius_m: float
    # Constant irradiance standing in for inter-reflections, as linear radiance per unit
    # albedo: without it shadowed surfaces would be black.
    ambient: RGB = (0.08, 0.08, 0.08)

    def __post_init__(self) -> None:
        for prim in self.primitives:
            if prim.material not in self.materials:
                raise ValueError(f"scene {self.name!r}: {prim.name!r} uses unknown material {prim.material!r}")
        names = [p.name for p in self.primitives]
        if len(set(names)) != len(names):
            raise ValueError(f"scene {self.name!r}: primitive names must be unique")

    @property
    def primitives(self) -> tuple[Primitive, ...]:
        return self.shell + self.objects

    @property
    def occluders(self) -> tuple[Primitive, ...]:
        """What can cast a shadow: objects that do not glow (a lamp does not shadow itself)."""
        return tuple(p for p in self.objects if not self.materials[p.material].emissive)

    def object_names(self) -> list[str]:
        return [p.name for p in self.primitives]
