"""The material palette shared by the synthetic rooms (linear reflectance, linear radiance).

Painted walls, ceilings and doors are untextured, as in real rooms, where they are the
hard case for matching and densification; floors, rugs, books and pictures carry texture.
"""

from __future__ import annotations

from lhgs.synth.room.scene import Material
from lhgs.synth.room.textures import BookSpines, Checker, ImageTexture, Planks

# Emitted radiance of a window pane (daylight) and of a ceiling panel: a window seen from
# inside is several times brighter than any lit wall, so it saturates a well-exposed frame
# and drives the auto-exposure, as in a real room.
WINDOW_RADIANCE = (6.0, 6.2, 6.8)
LAMP_RADIANCE = (9.0, 8.2, 6.8)


# A picture: (scikit-image sample name, width m, height m).
PictureSpec = tuple[str, float, float]


def palette(pictures: dict[str, PictureSpec]) -> dict[str, Material]:
    """The standard materials plus one material per entry of ``pictures`` (name -> spec)."""
    materials = {
        "paint_white": Material((0.78, 0.78, 0.76)),
        "paint_cream": Material((0.75, 0.68, 0.52)),
        "paint_sage": Material((0.45, 0.55, 0.42)),
        "paint_blue": Material((0.38, 0.48, 0.62)),
        "paint_rose": Material((0.70, 0.50, 0.48)),
        "paint_grey": Material((0.50, 0.50, 0.52)),
        "door_white": Material((0.70, 0.70, 0.68)),
        "wood_floor": Material((1.0, 1.0, 1.0), Planks(0.14, 1.2, salt=1)),
        "wood_dark": Material((0.5, 0.5, 0.5), Planks(0.09, 0.9, salt=2)),
        "wood_light": Material((0.65, 0.5, 0.32)),
        "fabric_grey": Material((0.35, 0.36, 0.38)),
        "fabric_blue": Material((0.12, 0.18, 0.35)),
        "linen": Material((0.80, 0.78, 0.72)),
        "metal": Material((0.55, 0.55, 0.58)),
        "black": Material((0.03, 0.03, 0.03)),
        "toy_red": Material((0.70, 0.06, 0.05)),
        "toy_yellow": Material((0.80, 0.62, 0.05)),
        "toy_green": Material((0.08, 0.45, 0.12)),
        "terracotta": Material((0.55, 0.25, 0.14)),
        "foliage": Material((0.8, 0.8, 0.8), ImageTexture("grass", (0.4, 0.4), repeat=True)),
        "rug_checker": Material((1.0, 1.0, 1.0), Checker(0.25, (0.7, 0.12, 0.1), (0.75, 0.72, 0.62))),
        "rug_gravel": Material((0.8, 0.75, 0.7), ImageTexture("gravel", (0.8, 0.8), repeat=True)),
        "brick": Material((0.7, 0.45, 0.35), ImageTexture("brick", (1.0, 1.0), repeat=True)),
        "books": Material((1.0, 1.0, 1.0), BookSpines(0.035, salt=3)),
        "window": Material((0.0, 0.0, 0.0), emission=WINDOW_RADIANCE),
        "lamp": Material((0.0, 0.0, 0.0), emission=LAMP_RADIANCE),
    }
    for name, (image, w, h) in pictures.items():
        materials[name] = Material((0.85, 0.85, 0.85), ImageTexture(image, (w, h)))
    return materials
