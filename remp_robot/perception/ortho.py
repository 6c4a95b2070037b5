"""A top-down orthographic view of the workspace made from a frame's points.

Pixel <-> workspace mapping (:class:`OrthoGrid`): pixel ``(row, col)`` is the cell
``x in [col * res, (col + 1) * res)``, ``y in [row * res, (row + 1) * res)`` of the table
(workspace frame, metres); its centre is ``((col + 0.5) res, (row + 0.5) res)``.  Row 0 is
the ``y = 0`` edge, so the image shows the table mirrored top-to-bottom compared with a
plot with y up.  OpenCV image coordinates ``(u, v) = (col, row)`` of pixel centres map to
the workspace by :meth:`OrthoGrid.to_workspace`; a polygon keeps its orientation (the
mapping is a pure scale and shift, no flip, in ``(u, v)`` vs ``(x, y)``).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

log = logging.getLogger(__name__)

TABLE_BAND_M = 0.0015  # cells whose mean height is within this of z = 0 are the table


@dataclass(frozen=True)
class OrthoGrid:
    """``rows x cols`` cells of ``resolution_m`` covering ``[0, width] x [0, depth]``."""

    resolution_m: float
    rows: int
    cols: int

    @classmethod
    def over(cls, width_m: float, depth_m: float, resolution_m: float) -> "OrthoGrid":
        """The grid over a ``width_m`` x ``depth_m`` workspace."""
        return cls(resolution_m, int(np.ceil(depth_m / resolution_m - 1e-9)), int(np.ceil(width_m / resolution_m - 1e-9)))

    @property
    def shape(self) -> tuple[int, int]:
        return self.rows, self.cols

    def to_workspace(self, uv: np.ndarray) -> np.ndarray:
        """``(..., 2)`` image coordinates ``(u = col, v = row)``, pixel centres at integers,
        to workspace ``(x, y)`` metres."""
        return (np.asarray(uv, dtype=float) + 0.5) * self.resolution_m

    def to_image(self, xy: np.ndarray) -> np.ndarray:
        """``(..., 2)`` workspace ``(x, y)`` metres to continuous image ``(u, v)``."""
        return np.asarray(xy, dtype=float) / self.resolution_m - 0.5

    def cell_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integer ``(row, col)`` of each ``(N, 2)`` point and whether it lies on the grid."""
        col = np.floor(xy[:, 0] / self.resolution_m).astype(np.int64)
        row = np.floor(xy[:, 1] / self.resolution_m).astype(np.int64)
        inside = (col >= 0) & (col < self.cols) & (row >= 0) & (row < self.rows)
        return row, col, inside


@dataclass(frozen=True, eq=False)
class OrthoView:
    """The view.  All maps are ``(rows, cols)`` over :attr:`grid`.

    height: float32 metres above the table, the highest point of each cell (NaN: no point).
    mean_height: float32 metres, the mean of each cell's points (NaN: no point).
    color: uint8 ``(rows, cols, 3)`` RGB, the mean colour of each cell's points within
      ``top_band_m`` of its highest point (0 where no point).
    valid: bool, the cell holds at least one point.
    count: int32, points per cell.
    """

    grid: OrthoGrid
    height: np.ndarray
    mean_height: np.ndarray
    color: np.ndarray
    valid: np.ndarray
    count: np.ndarray

    def table_cells(self) -> np.ndarray:
        """``(rows, cols)`` bool: the cells seen at table height (within :data:`TABLE_BAND_M`)."""
        return self.valid & (np.abs(np.nan_to_num(self.mean_height, nan=1.0)) < TABLE_BAND_M)


def make_ortho(points: np.ndarray, colors: np.ndarray, grid: OrthoGrid, top_band_m: float = 0.003) -> OrthoView:
    """Bin ``(N, 3)`` workspace points (table at z = 0) and their ``(N, 3)`` uint8 colours
    into ``grid`` (vectorised: ``np.maximum.at`` and ``np.bincount``)."""
    row, col, inside = grid.cell_of(points[:, :2])
    idx = (row * grid.cols + col)[inside]
    z = points[inside, 2].astype(np.float64)
    rgb = colors[inside].astype(np.float64)
    n = grid.rows * grid.cols
    count = np.bincount(idx, minlength=n)
    top = np.full(n, -np.inf)
    np.maximum.at(top, idx, z)
    mean = np.bincount(idx, weights=z, minlength=n) / np.maximum(count, 1)
    near_top = z >= top[idx] - top_band_m
    ci = idx[near_top]
    cn = np.bincount(ci, minlength=n)
    col_map = np.stack([np.bincount(ci, weights=rgb[near_top, c], minlength=n) for c in range(3)], axis=1)
    col_map = np.round(col_map / np.maximum(cn, 1)[:, None]).astype(np.uint8)
    valid = count > 0
    top[~valid] = np.nan
    mean[~valid] = np.nan
    shp = grid.shape
    log.debug("ortho: %d of %d points on a %dx%d grid, %.1f %% cells seen", len(idx), len(points),
              grid.cols, grid.rows, 100.0 * valid.mean())
    return OrthoView(grid, top.astype(np.float32).reshape(shp), mean.astype(np.float32).reshape(shp),
                     col_map.reshape(*shp, 3), valid.reshape(shp), count.astype(np.int32).reshape(shp))
