"""Building blocks of a room: its shell, openings, lights and furniture, as primitives.

The room spans [0, X] x [0, Y] x [0, Z] metres (y up). Walls are named by the plane
they lie in: ``x0`` (x = 0), ``x1`` (x = X), ``z0`` (z = 0), ``z1`` (z = Z). A position on
a wall is (u, v): u the horizontal coordinate along it (z on x-walls, x on z-walls), v
the height.
"""

from __future__ import annotations

from lhgs.synth.room.materials import PictureSpec
from lhgs.synth.room.primitives import Box, Cylinder, Primitive, Quad, Sphere, Vec3
from lhgs.synth.room.scene import AreaLight

# How far a window pane or ceiling panel sits inside the wall plane (metres): enough to
# win the closest-hit test against the wall behind it in float32.
INSET_M = 2e-3
# Thickness of pictures and door leaves standing proud of their wall (metres).
PICTURE_DEPTH_M = 0.02
DOOR_DEPTH_M = 0.04


def room_shell(size: Vec3, walls: dict[str, str], floor: str, ceiling: str) -> tuple[Quad, ...]:
    """Floor, ceiling and the four walls (``walls``: wall name -> material)."""
    X, Y, Z = size
    return (
        Quad(1, 0.0, (0.0, 0.0), (X, Z), floor, "floor"),
        Quad(1, Y, (0.0, 0.0), (X, Z), ceiling, "ceiling"),
        Quad(0, 0.0, (0.0, 0.0), (Y, Z), walls["x0"], "wall_x0"),
        Quad(0, X, (0.0, 0.0), (Y, Z), walls["x1"], "wall_x1"),
        Quad(2, 0.0, (0.0, 0.0), (X, Y), walls["z0"], "wall_z0"),
        Quad(2, Z, (0.0, 0.0), (X, Y), walls["z1"], "wall_z1"),
    )


def _wall_frame(size: Vec3, wall: str) -> tuple[int, int, float, float]:
    """(normal axis, horizontal axis, wall plane coordinate, direction into the room)."""
    X, _, Z = size
    frames = {"x0": (0, 2, 0.0, 1.0), "x1": (0, 2, X, -1.0), "z0": (2, 0, 0.0, 1.0), "z1": (2, 0, Z, -1.0)}
    if wall not in frames:
        raise ValueError(f"unknown wall {wall!r} (known: {', '.join(frames)})")
    return frames[wall]


def on_wall(size: Vec3, wall: str, u: tuple[float, float], v: tuple[float, float], depth_m: float) -> tuple[Vec3, Vec3]:
    """Corners (lo, hi) of a box on ``wall`` spanning u and v and standing ``depth_m`` out."""
    axis, along, plane, inward = _wall_frame(size, wall)
    lo, hi = [0.0, v[0], 0.0], [0.0, v[1], 0.0]
    lo[along], hi[along] = u
    lo[axis], hi[axis] = sorted((plane, plane + inward * depth_m))
    return (lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2])


def window(size: Vec3, wall: str, u: tuple[float, float], v: tuple[float, float],
           radiance: Vec3) -> tuple[Quad, AreaLight]:
    """A glowing pane just inside ``wall`` and the area light it is (material ``window``)."""
    axis, along, plane, inward = _wall_frame(size, wall)
    # Quad bounds are in increasing axis order: (y, z) on x-walls, (x, y) on z-walls.
    lo, hi = ((v[0], u[0]), (v[1], u[1])) if axis == 0 else ((u[0], v[0]), (u[1], v[1]))
    pane = Quad(axis, plane + inward * INSET_M, lo, hi, "window", f"window_{wall}")
    return pane, AreaLight(pane, inward, radiance)


def ceiling_panel(size: Vec3, centre_xz: tuple[float, float], half_m: float, radiance: Vec3) -> tuple[Quad, AreaLight]:
    """A square glowing panel just below the ceiling, lighting downwards (material ``lamp``)."""
    cx, cz = centre_xz
    panel = Quad(1, size[1] - INSET_M, (cx - half_m, cz - half_m), (cx + half_m, cz + half_m), "lamp", "ceiling_light")
    return panel, AreaLight(panel, -1.0, radiance)


def picture(size: Vec3, wall: str, u0: float, v0: float, spec: PictureSpec, name: str) -> Box:
    """A framed picture whose material is ``name`` (made by materials.palette from ``spec``)."""
    _, w, h = spec
    lo, hi = on_wall(size, wall, (u0, u0 + w), (v0, v0 + h), PICTURE_DEPTH_M)
    return Box(lo, hi, name, name)


def door(size: Vec3, wall: str, u0: float, width_m: float = 0.85, height_m: float = 2.05) -> tuple[Primitive, ...]:
    """A door leaf standing out of ``wall`` with a spherical knob."""
    lo, hi = on_wall(size, wall, (u0, u0 + width_m), (0.0, height_m), DOOR_DEPTH_M)
    axis, along, plane, inward = _wall_frame(size, wall)
    knob = [0.0, 1.0, 0.0]
    knob[along] = u0 + width_m - 0.08
    knob[axis] = plane + inward * (DOOR_DEPTH_M + 0.03)
    return (Box(lo, hi, "door_white", f"door_{wall}"),
            Sphere((knob[0], knob[1], knob[2]), 0.03, "metal", f"knob_{wall}"))


def bed(name: str, lo_xz: tuple[float, float], hi_xz: tuple[float, float], head: str,
        cover: str) -> tuple[Primitive, ...]:
    """Frame, mattress, cover and a headboard on side ``head`` (one of x0, x1, z0, z1 of
    the bed's own footprint)."""
    (x0, z0), (x1, z1) = lo_xz, hi_xz
    board = {"x0": ((x0, 0.0, z0), (x0 + 0.06, 1.05, z1)), "x1": ((x1 - 0.06, 0.0, z0), (x1, 1.05, z1)),
             "z0": ((x0, 0.0, z0), (x1, 1.05, z0 + 0.06)), "z1": ((x0, 0.0, z1 - 0.06), (x1, 1.05, z1))}[head]
    return (
        Box((x0, 0.0, z0), (x1, 0.3, z1), "wood_dark", f"{name}_frame"),
        Box((x0 + 0.03, 0.3, z0 + 0.03), (x1 - 0.03, 0.52, z1 - 0.03), cover, f"{name}_mattress"),
        Box(*board, "wood_light", f"{name}_headboard"),
    )


def table(name: str, lo_xz: tuple[float, float], hi_xz: tuple[float, float], height_m: float,
          top: str) -> tuple[Primitive, ...]:
    """A top on four cylindrical legs."""
    (x0, z0), (x1, z1) = lo_xz, hi_xz
    legs = tuple(
        Cylinder((x, z), 0.025, 0.0, height_m - 0.04, "metal", f"{name}_leg{i}")
        for i, (x, z) in enumerate([(x0 + 0.05, z0 + 0.05), (x1 - 0.05, z0 + 0.05), (x0 + 0.05, z1 - 0.05),
                                    (x1 - 0.05, z1 - 0.05)])
    )
    return (Box((x0, height_m - 0.04, z0), (x1, height_m, z1), top, f"{name}_top"),) + legs


def shelf(name: str, lo: Vec3, hi: Vec3, boards: int) -> tuple[Primitive, ...]:
    """An open bookcase between corners lo and hi: bottom, top and ``boards - 1`` boards,
    with a row of books on each of the ``boards`` compartments."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    parts: list[Primitive] = [
        Box((x0, y0, z0), (x1, y0 + 0.03, z1), "wood_light", f"{name}_bottom"),
        Box((x0, y1 - 0.03, z0), (x1, y1, z1), "wood_light", f"{name}_top"),
    ]
    step = (y1 - y0) / boards
    for k in range(1, boards):
        y = y0 + k * step
        parts.append(Box((x0, y - 0.015, z0), (x1, y + 0.015, z1), "wood_light", f"{name}_board{k}"))
    for k in range(boards):
        y = y0 + k * step + 0.03
        # Books fill the board's width with a margin, 70 % of the compartment height.
        inset_x, inset_z = (0.02, 0.04) if (x1 - x0) > (z1 - z0) else (0.04, 0.02)
        parts.append(Box((x0 + inset_x, y, z0 + inset_z), (x1 - inset_x, y + 0.7 * step, z1 - inset_z), "books",
                         f"{name}_books{k}"))
    return tuple(parts)


def sofa(name: str, lo_xz: tuple[float, float], hi_xz: tuple[float, float], back: str,
         fabric: str) -> tuple[Primitive, ...]:
    """Seat, back (on footprint side ``back``: z0 or z1) and two arms."""
    (x0, z0), (x1, z1) = lo_xz, hi_xz
    zb = (z1 - 0.2, z1) if back == "z1" else (z0, z0 + 0.2)
    return (
        Box((x0, 0.0, z0), (x1, 0.42, z1), fabric, f"{name}_seat"),
        Box((x0, 0.42, zb[0]), (x1, 0.85, zb[1]), fabric, f"{name}_back"),
        Box((x0, 0.42, z0), (x0 + 0.18, 0.62, z1), fabric, f"{name}_arm0"),
        Box((x1 - 0.18, 0.42, z0), (x1, 0.62, z1), fabric, f"{name}_arm1"),
    )


def lamp(name: str, centre_xz: tuple[float, float], base_y: float, height_m: float) -> tuple[Primitive, ...]:
    """A table or floor lamp: thin stem and a cylindrical shade (unlit: decoration)."""
    x, z = centre_xz
    return (
        Cylinder((x, z), 0.015, base_y, base_y + height_m - 0.18, "metal", f"{name}_stem"),
        Cylinder((x, z), 0.13, base_y + height_m - 0.2, base_y + height_m, "linen", f"{name}_shade"),
    )


def plant(name: str, centre_xz: tuple[float, float], height_m: float) -> tuple[Primitive, ...]:
    """A pot (cylinder) with a round crown of foliage (sphere)."""
    x, z = centre_xz
    crown = 0.25 * height_m + 0.1
    return (
        Cylinder((x, z), 0.16, 0.0, 0.35, "terracotta", f"{name}_pot"),
        Sphere((x, 0.35 + crown * 0.9, z), crown, "foliage", f"{name}_crown"),
    )


def rug(name: str, lo_xz: tuple[float, float], hi_xz: tuple[float, float], material: str) -> Box:
    return Box((lo_xz[0], 0.0, lo_xz[1]), (hi_xz[0], 0.012, hi_xz[1]), material, name)
