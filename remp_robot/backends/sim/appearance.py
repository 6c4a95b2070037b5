"""How the sim's objects look: the hard cases of a real table, selectable by name.

``sim.appearance`` (config) picks one condition for every object of a world:

- ``plain``: each object one flat colour (the case's, else a palette colour);
- ``printed``: book-cover-like tops -- a base colour with colour blocks (title bands,
  pictures), stripes and print specks (lines of small dark or light marks), drawn
  procedurally from a seed per object, so each top is asymmetric even where its outline
  is not;
- ``one_color``: every object the same colour, close to the table's grey;
- ``thin``: heights times :data:`THIN_SCALE`, at least :data:`THIN_MIN_M` (envelopes,
  trays, thin books), plain colours;
- ``thin_printed``: thin and printed.

``sim.lighting`` picks the light of the renders (:data:`LIGHTING`): ``default``, ``side``
(low light from one side with shadows), ``dim`` and ``warm``.

Thin objects are a physical change (the bodies are thinner), so :func:`apply_appearance`
gives the scene the world is built from; the case file's heights stay what they are.
"""
from __future__ import annotations

import zlib
from dataclasses import replace

import numpy as np

from remp_robot.model.scene import Scene

APPEARANCES = ("plain", "printed", "one_color", "thin", "thin_printed")
THIN_SCALE = 0.3
THIN_MIN_M = 0.008
ONE_COLOR = "#a39a8a"  # close to the table's grey (0.62, 0.60, 0.56)
TEXTURE_M_PER_PX = 0.001

# getCameraImage keyword arguments per lighting (TinyRenderer's light model)
LIGHTING: dict[str, dict] = {
    "default": {"lightDirection": [0.3, -0.4, 1.0], "shadow": 0},
    "side": {"lightDirection": [1.0, 0.6, 0.45], "shadow": 1, "lightAmbientCoeff": 0.45,
             "lightDiffuseCoeff": 0.55, "lightSpecularCoeff": 0.05},
    "dim": {"lightDirection": [-0.2, 0.3, 1.0], "shadow": 0, "lightAmbientCoeff": 0.35,
            "lightDiffuseCoeff": 0.35, "lightSpecularCoeff": 0.0},
    "warm": {"lightDirection": [-0.5, -0.2, 0.8], "shadow": 1, "lightColor": [1.0, 0.85, 0.65]},
}

_INKS = ((250, 250, 245), (20, 20, 25), (200, 30, 45), (30, 80, 170), (240, 200, 40), (40, 140, 70),
         (120, 60, 140), (158, 153, 143), (230, 120, 30), (90, 90, 90))


def is_printed(appearance: str) -> bool:
    return appearance in ("printed", "thin_printed")


def is_thin(appearance: str) -> bool:
    return appearance in ("thin", "thin_printed")


def apply_appearance(scene: Scene, appearance: str) -> Scene:
    """The scene as the sim builds it under ``appearance`` (thin heights, one colour)."""
    if appearance not in APPEARANCES:
        raise ValueError(f"unknown sim appearance {appearance!r} (known: {', '.join(APPEARANCES)})")
    objs = scene.objects
    if is_thin(appearance):
        objs = tuple(replace(o, height=max(THIN_MIN_M, THIN_SCALE * o.height)) for o in objs)
    if appearance == "one_color":
        objs = tuple(replace(o, color=ONE_COLOR) for o in objs)
    return replace(scene, objects=objs) if objs is not scene.objects else scene


def object_seed(object_id: str, index: int) -> int:
    """A stable seed per object (the same cover in every world of a case)."""
    return zlib.crc32(f"{index}:{object_id}".encode()) & 0x7FFFFFFF


def hex_rgb(color: str) -> np.ndarray:
    """``"#rrggbb"`` as uint8 ``(3,)``."""
    c = color.lstrip("#")
    return np.array([int(c[i:i + 2], 16) for i in (0, 2, 4)], dtype=np.uint8)


def cover_texture(size_m: tuple[float, float], base: str, seed: int, px_m: float = TEXTURE_M_PER_PX) -> np.ndarray:
    """A book-cover-like image ``(H, W, 3)`` uint8 over a ``size_m = (w, h)`` box of the
    object frame; row 0 is the box's ``y = ymax`` edge (see :func:`top_uv`).

    Base colour ``base`` with one or two colour blocks, a set of stripes and lines of
    print specks, all placed at random from ``seed`` (never symmetric by construction).
    """
    rng = np.random.default_rng(seed)
    w = max(8, int(round(size_m[0] / px_m)))
    h = max(8, int(round(size_m[1] / px_m)))
    img = np.empty((h, w, 3), np.uint8)
    img[:] = hex_rgb(base)
    yy, xx = np.mgrid[0:h, 0:w]
    inks = [np.array(c, np.uint8) for c in _INKS]

    def ink() -> np.ndarray:
        return inks[int(rng.integers(len(inks)))]

    # colour blocks: a title band across the cover and a picture box, off-centre
    for _ in range(int(rng.integers(1, 3))):
        bw, bh = rng.uniform(0.25, 0.7) * w, rng.uniform(0.15, 0.4) * h
        x0, y0 = rng.uniform(0.05, 0.95) * w - bw / 2, rng.uniform(0.05, 0.95) * h - bh / 2
        img[(xx >= x0) & (xx < x0 + bw) & (yy >= y0) & (yy < y0 + bh)] = ink()
    # stripes at one angle, 3-10 mm wide
    ang = rng.uniform(0, np.pi)
    d = xx * np.cos(ang) + yy * np.sin(ang)
    col = ink()
    for _ in range(int(rng.integers(1, 4))):
        c0 = rng.uniform(d.min(), d.max())
        width = rng.uniform(3, 10) * 0.001 / px_m
        img[(d >= c0) & (d < c0 + width)] = col
    # print: lines of small marks (text), dark or light
    col = ink()
    for _ in range(int(rng.integers(2, 6))):
        y = int(rng.uniform(0.1, 0.9) * h)
        x = rng.uniform(0.05, 0.4) * w
        x_end = x + rng.uniform(0.3, 0.6) * w
        th = max(1, int(round(rng.uniform(1.5, 3.0) * 0.001 / px_m)))
        while x < min(x_end, w - 1):
            mw = max(1, int(round(rng.uniform(0.8, 2.5) * 0.001 / px_m)))
            img[y:y + th, int(x):int(x) + mw] = col
            x += mw + rng.uniform(0.8, 2.0) * 0.001 / px_m
    # scattered specks
    n = int(rng.integers(20, 60))
    sx, sy = rng.integers(0, w, n), rng.integers(0, h, n)
    img[sy, sx] = [inks[int(k)] for k in rng.integers(0, len(inks), n)]
    return img


def top_uv(xy: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Texture coordinates ``(N, 2)`` of object-frame points over the box ``[lo, hi]``
    (PyBullet reads texture row 0 at v = 1; row 0 of :func:`cover_texture` is ``y = hi``)."""
    u = (xy[:, 0] - lo[0]) / (hi[0] - lo[0])
    v = (xy[:, 1] - lo[1]) / (hi[1] - lo[1])
    return np.stack([u, v], axis=1)
