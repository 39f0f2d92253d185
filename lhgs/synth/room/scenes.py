"""The five named rooms, after the paper's synthetic set, and a plain box room.

Each room has its own size, layout and sweep radius (0.2 m in small rooms, 0.3 m in large
ones, as in the paper). Geometry is fixed by the name; the seed only drives the camera
and its effects. Sweep centres leave at least 0.5 m of free space around the camera ring.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from lhgs.synth.room import furniture as fu
from lhgs.synth.room.materials import LAMP_RADIANCE, WINDOW_RADIANCE, palette
from lhgs.synth.room.primitives import Box, Cylinder, Primitive, Quad, Sphere, Vec3
from lhgs.synth.room.scene import AreaLight, Material, Scene
from lhgs.synth.room.textures import ImageTexture

# Camera ring radius in small and in large rooms: the paper's 20 or 30 cm by scene scale.
SMALL_ROOM_RADIUS_M, LARGE_ROOM_RADIUS_M = 0.2, 0.3


def _scene(
    name: str,
    size: Vec3,
    walls: dict[str, str],
    materials: dict[str, Material],
    objects: Iterable[Primitive],
    lights: Iterable[tuple[Quad, AreaLight]],
    centre: Vec3,
    radius_m: float,
) -> Scene:
    lights = tuple(lights)
    return Scene(
        name=name,
        room_size_m=size,
        shell=fu.room_shell(size, walls, "wood_floor", "paint_white"),
        objects=tuple(objects) + tuple(q for q, _ in lights),
        materials=materials,
        lights=tuple(light for _, light in lights),
        sweep_centre_m=centre,
        sweep_radius_m=radius_m,
    )


def playroom() -> Scene:
    size = (4.0, 2.6, 3.6)
    art = {"art_astronaut": ("astronaut", 0.7, 0.7), "art_chelsea": ("chelsea", 0.6, 0.4)}
    objects = [
        *fu.door(size, "z0", 0.4),
        fu.picture(size, "z1", 1.6, 1.2, art["art_astronaut"], "art_astronaut"),
        fu.picture(size, "x0", 1.4, 1.4, art["art_chelsea"], "art_chelsea"),
        fu.rug("rug", (1.0, 1.0), (3.0, 2.6), "rug_checker"),
        *fu.shelf("shelf", (0.3, 0.0, 3.25), (1.3, 1.6, 3.6), boards=4),
        Box((2.6, 0.0, 3.15), (3.4, 0.5, 3.6), "toy_red", "toy_chest"),
        Sphere((1.0, 0.15, 1.0), 0.15, "toy_red", "ball_red"),
        Sphere((3.0, 0.12, 0.8), 0.12, "toy_yellow", "ball_yellow"),
        Sphere((2.9, 0.62, 3.35), 0.12, "toy_green", "ball_green"),
        Cylinder((0.6, 0.8), 0.2, 0.0, 0.4, "toy_yellow", "drum"),
        *fu.table("kids_table", (0.3, 1.9), (1.0, 2.8), 0.5, "wood_light"),
    ]
    lights = [fu.window(size, "x1", (1.1, 2.5), (0.9, 2.1), WINDOW_RADIANCE),
              fu.ceiling_panel(size, (2.0, 1.8), 0.3, LAMP_RADIANCE)]
    walls = {"x0": "paint_cream", "x1": "paint_cream", "z0": "paint_sage", "z1": "paint_cream"}
    return _scene("playroom", size, walls, palette(art), objects, lights, (2.0, 1.5, 1.8), SMALL_ROOM_RADIUS_M)


def bedroom() -> Scene:
    size = (3.4, 2.5, 3.0)
    art = {"art_coffee": ("coffee", 0.6, 0.4)}
    objects = [
        *fu.door(size, "x1", 0.3),
        fu.picture(size, "x0", 1.9, 1.2, art["art_coffee"], "art_coffee"),
        *fu.bed("bed", (0.3, 1.2), (1.7, 3.0), "z1", "fabric_blue"),
        Box((1.75, 0.0, 2.55), (2.2, 0.5, 3.0), "wood_light", "nightstand"),
        *fu.lamp("lamp", (1.97, 2.77), 0.5, 0.45),
        Box((2.8, 0.0, 1.6), (3.4, 2.1, 2.8), "wood_dark", "wardrobe"),
        fu.rug("rug", (1.8, 0.3), (3.0, 1.5), "rug_gravel"),
    ]
    lights = [fu.window(size, "z0", (0.5, 1.7), (1.0, 2.0), WINDOW_RADIANCE),
              fu.ceiling_panel(size, (1.7, 1.5), 0.25, LAMP_RADIANCE)]
    walls = {"x0": "paint_blue", "x1": "paint_white", "z0": "paint_white", "z1": "paint_white"}
    return _scene("bedroom", size, walls, palette(art), objects, lights, (2.1, 1.5, 1.2), SMALL_ROOM_RADIUS_M)


def primary_bedroom() -> Scene:
    size = (5.2, 2.7, 4.4)
    art = {"art_rocket": ("rocket", 0.9, 0.6), "art_ihc": ("immunohistochemistry", 0.8, 0.8)}
    objects = [
        *fu.door(size, "z0", 0.4),
        fu.picture(size, "x0", 1.25, 1.2, art["art_rocket"], "art_rocket"),
        fu.picture(size, "z1", 2.2, 1.4, art["art_ihc"], "art_ihc"),
        *fu.bed("bed", (1.6, 2.3), (3.6, 4.4), "z1", "linen"),
        Box((1.0, 0.0, 3.9), (1.5, 0.55, 4.4), "wood_light", "nightstand0"),
        Box((3.7, 0.0, 3.9), (4.2, 0.55, 4.4), "wood_light", "nightstand1"),
        *fu.lamp("lamp0", (1.25, 4.15), 0.55, 0.45),
        *fu.lamp("lamp1", (3.95, 4.15), 0.55, 0.45),
        Box((0.0, 0.0, 1.0), (0.5, 0.9, 2.4), "wood_dark", "dresser"),
        *fu.sofa("armchair", (4.2, 0.3), (5.0, 1.1), "z0", "fabric_blue"),
        fu.rug("rug", (1.3, 0.9), (3.9, 2.2), "rug_gravel"),
        *fu.plant("plant", (4.8, 3.9), 1.1),
    ]
    lights = [fu.window(size, "x1", (1.0, 3.4), (0.8, 2.3), WINDOW_RADIANCE),
              fu.ceiling_panel(size, (2.6, 2.2), 0.3, LAMP_RADIANCE)]
    walls = {"x0": "paint_cream", "x1": "paint_cream", "z0": "paint_cream", "z1": "paint_rose"}
    return _scene("primary_bedroom", size, walls, palette(art), objects, lights, (2.6, 1.5, 1.5), LARGE_ROOM_RADIUS_M)


def living_room() -> Scene:
    size = (6.0, 2.8, 5.0)
    art = {"art_hubble": ("hubble_deep_field", 1.0, 0.8), "art_chelsea": ("chelsea", 0.6, 0.4)}
    objects = [
        *fu.door(size, "z0", 4.6),
        fu.picture(size, "z1", 2.2, 1.3, art["art_hubble"], "art_hubble"),
        fu.picture(size, "x0", 3.2, 1.2, art["art_chelsea"], "art_chelsea"),
        *fu.sofa("sofa", (1.5, 4.1), (4.0, 5.0), "z1", "fabric_grey"),
        *fu.table("coffee_table", (2.2, 3.1), (3.4, 3.7), 0.45, "wood_dark"),
        Cylinder((3.1, 3.4), 0.06, 0.45, 0.7, "terracotta", "vase"),
        Box((2.0, 0.0, 0.0), (4.0, 0.5, 0.45), "wood_light", "tv_unit"),
        Box((2.3, 0.8, 0.0), (3.7, 1.6, 0.07), "black", "tv"),
        *fu.shelf("bookcase", (0.0, 0.0, 1.0), (0.35, 2.0, 2.6), boards=5),
        *fu.plant("plant0", (5.5, 4.5), 1.0),
        *fu.plant("plant1", (0.5, 4.4), 1.3),
        *fu.lamp("floor_lamp", (4.4, 4.6), 0.0, 1.6),
        fu.rug("rug", (1.8, 2.8), (3.8, 4.0), "rug_checker"),
    ]
    lights = [fu.window(size, "x1", (1.2, 3.8), (0.7, 2.3), WINDOW_RADIANCE),
              fu.ceiling_panel(size, (3.0, 2.5), 0.35, LAMP_RADIANCE)]
    walls = {"x0": "paint_grey", "x1": "paint_white", "z0": "paint_white", "z1": "paint_white"}
    return _scene("living_room", size, walls, palette(art), objects, lights, (3.0, 1.5, 2.1), LARGE_ROOM_RADIUS_M)


def studio() -> Scene:
    size = (7.0, 3.0, 4.2)
    art = {"art_astronaut": ("astronaut", 0.8, 0.8), "art_rocket": ("rocket", 0.9, 0.6)}
    backsplash_lo, backsplash_hi = fu.on_wall(size, "x0", (0.5, 3.5), (0.9, 1.5), 0.01)
    objects = [
        *fu.door(size, "z0", 1.2),
        Box((0.0, 0.0, 0.5), (0.6, 0.9, 3.5), "wood_light", "counter"),
        Box(backsplash_lo, backsplash_hi, "brick", "backsplash"),
        Box((0.0, 1.6, 0.5), (0.35, 2.3, 3.5), "door_white", "wall_cabinets"),
        *fu.bed("bed", (5.2, 1.8), (7.0, 3.4), "x1", "linen"),
        *fu.table("desk", (3.0, 3.6), (4.4, 4.2), 0.75, "wood_dark"),
        Cylinder((3.7, 3.2), 0.2, 0.0, 0.45, "fabric_blue", "stool"),
        *fu.shelf("shelf", (4.0, 0.0, 0.0), (5.4, 1.2, 0.35), boards=3),
        fu.picture(size, "z1", 3.2, 1.4, art["art_astronaut"], "art_astronaut"),
        fu.picture(size, "x1", 2.1, 1.3, art["art_rocket"], "art_rocket"),
        fu.rug("rug", (2.5, 1.2), (4.5, 2.6), "rug_gravel"),
        *fu.plant("plant", (6.6, 0.4), 1.2),
    ]
    lights = [fu.window(size, "z1", (4.6, 6.6), (0.9, 2.4), WINDOW_RADIANCE),
              fu.ceiling_panel(size, (3.5, 2.1), 0.35, LAMP_RADIANCE)]
    walls = {"x0": "paint_white", "x1": "paint_white", "z0": "paint_white", "z1": "paint_sage"}
    return _scene("studio", size, walls, palette(art), objects, lights, (3.3, 1.55, 2.0), LARGE_ROOM_RADIUS_M)


def box_room(size_m: Vec3 = (4.0, 2.6, 4.0), sweep_radius_m: float = SMALL_ROOM_RADIUS_M,
             textured: bool = True) -> Scene:
    """An empty room: six planes, a ceiling light, the camera ring in its middle. With
    ``textured`` every wall carries a repeating photograph (features for matching); without
    it the walls are plain paint. Meant for analytic tests of other components."""
    X, Y, Z = size_m
    walls = {"x0": "paint_cream", "x1": "paint_cream", "z0": "paint_sage", "z1": "paint_blue"}
    materials = palette({})
    if textured:
        for wall, image in zip(("x0", "x1", "z0", "z1"), ("brick", "gravel", "astronaut", "coffee")):
            materials[f"tex_{wall}"] = Material((0.8, 0.8, 0.8), ImageTexture(image, (1.0, 1.0), repeat=True))
            walls[wall] = f"tex_{wall}"
    lights = [fu.ceiling_panel(size_m, (X / 2, Z / 2), 0.3, LAMP_RADIANCE)]
    return _scene("box_room", size_m, walls, materials, (), lights, (X / 2, min(1.5, Y / 2), Z / 2), sweep_radius_m)


# Scene name -> builder. Insertion order is the order of `lhgs synth all`.
SCENES: dict[str, Callable[[], Scene]] = {
    "playroom": playroom,
    "bedroom": bedroom,
    "primary_bedroom": primary_bedroom,
    "living_room": living_room,
    "studio": studio,
}
