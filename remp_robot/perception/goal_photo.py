"""Goal photos: a top-down orthographic colour view of the table, with its scale.

A goal photo is the PNG ``capture`` writes (or a user makes): 8-bit RGB, one pixel per
``resolution_m`` of the table, row 0 along the workspace's ``y = 0`` edge and column 0
along ``x = 0`` (the mapping of :class:`~remp_robot.perception.ortho.OrthoGrid`).  Its
PNG text chunks say so:

- ``remp:format`` = ``remp-goal/1``
- ``remp:resolution_m``, ``remp:workspace_width_m``, ``remp:workspace_depth_m``
- ``remp:frame`` = a sentence describing the pixel <-> workspace mapping

Beside it, ``<name>.height.png`` (16-bit, height above the table in units of
``remp:height_scale_m``, 0 = no reading) carries the height map, which the depth
segmenter needs.  A user-made photo must be such a view: taken straight down (or
rectified), cropped to the workspace, at a known scale, with the height map from any
depth camera; without the height map the goal cannot be read (a colour-only photo
does not separate objects from the table reliably).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from remp_robot.errors import InputError
from remp_robot.model.files import atomic_path, atomic_write
from remp_robot.perception.ortho import OrthoGrid, OrthoView

GOAL_FORMAT = "remp-goal/1"
HEIGHT_SCALE_M = 0.0001
FRAME_NOTE = ("pixel (row, col) covers x in [col*res, (col+1)*res), y in [row*res, (row+1)*res) of the "
              "workspace frame; row 0 is the y = 0 edge")


class GoalPhotoError(InputError):
    """A goal photo cannot be used."""


def height_path(png: Path) -> Path:
    png = Path(png)
    return png.with_name(png.stem + ".height.png")


def write_goal_photo(view: OrthoView, path: str | Path, width_m: float, depth_m: float) -> Path:
    """Write ``view`` as a goal photo (colour PNG with metadata + height PNG beside it)."""
    import cv2
    from PIL import Image, PngImagePlugin

    path = Path(path)
    info = PngImagePlugin.PngInfo()
    for k, v in {"format": GOAL_FORMAT, "resolution_m": view.grid.resolution_m, "workspace_width_m": width_m,
                 "workspace_depth_m": depth_m, "height_scale_m": HEIGHT_SCALE_M, "frame": FRAME_NOTE}.items():
        info.add_text(f"remp:{k}", str(v))
    h = np.where(view.valid & np.isfinite(view.height), np.clip(view.height, 0, None) / HEIGHT_SCALE_M + 1, 0)
    ok, height_png = cv2.imencode(".png", np.clip(np.round(h), 0, 65535).astype(np.uint16))
    if not ok:
        raise RuntimeError("OpenCV could not encode the height map as PNG")
    atomic_write(height_path(path), height_png.tobytes())
    with atomic_path(path) as tmp:
        Image.fromarray(np.ascontiguousarray(view.color)).save(tmp, format="PNG", pnginfo=info)
    return path


def read_goal_photo(path: str | Path) -> tuple[OrthoView, float, float]:
    """The view of a goal photo and its workspace ``(width_m, depth_m)``."""
    import cv2
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    try:
        img = Image.open(path)
        img.load()
    except FileNotFoundError:
        raise GoalPhotoError(f"{path}: no such goal photo") from None
    except (OSError, UnidentifiedImageError) as e:
        raise GoalPhotoError(f"{path}: not a readable image ({e})") from None
    meta = {k[5:]: v for k, v in getattr(img, "text", {}).items() if k.startswith("remp:")}
    if meta.get("format") != GOAL_FORMAT:
        raise GoalPhotoError(f"{path}: not a {GOAL_FORMAT} goal photo (no remp:format text chunk); make one with "
                             "`remp-robot capture`, or see the goal-photo notes in the README")
    try:
        res = float(meta["resolution_m"])
        width, depth = float(meta["workspace_width_m"]), float(meta["workspace_depth_m"])
        hscale = float(meta.get("height_scale_m", HEIGHT_SCALE_M))
    except (KeyError, ValueError) as e:
        raise GoalPhotoError(f"{path}: goal photo metadata incomplete or not numbers ({e})") from None
    color = np.asarray(img.convert("RGB"), dtype=np.uint8)
    grid = OrthoGrid.over(width, depth, res)
    if color.shape[:2] != grid.shape:
        raise GoalPhotoError(f"{path}: image is {color.shape[1]}x{color.shape[0]} px but {width} x {depth} m at "
                             f"{res} m/px needs {grid.cols}x{grid.rows}")
    hp = height_path(path)
    raw = cv2.imread(str(hp), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint16 or raw.shape != grid.shape:
        raise GoalPhotoError(f"{hp}: missing or not a 16-bit {grid.cols}x{grid.rows} height map (the goal photo "
                             "needs its height map beside it)")
    valid = raw > 0
    height = np.where(valid, (raw.astype(np.float32) - 1) * np.float32(hscale), np.nan).astype(np.float32)
    view = OrthoView(grid=grid, height=height, mean_height=height.copy(), color=color, valid=valid,
                     count=valid.astype(np.int32))
    return view, width, depth
