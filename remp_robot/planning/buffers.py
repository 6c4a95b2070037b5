"""Buffer poses: where to park an object that is in the way, chosen from the free space.

When a push object's corridor (or goal) is blocked and no free spot is near the
blocker, the random and around-the-current-pose samples rarely find a place for it.
Here the free table area (the table minus the other objects, grown by the planner
margin, minus the regions to keep clear: the corridor, unfinished objects' goals) is
rasterised with OpenCV and its distance transform gives the centres of the largest
free regions.  The object is tried there (its footprint's centroid on the region's
centre) at a few headings, and every pose returned is checked exactly (valid in the
state, clear of the regions to avoid).  When nothing fits with the goals kept clear,
the goals of other unfinished objects are allowed, so the parked object may later need
another move (the callers rank such poses lower).
"""
from __future__ import annotations

import math

import cv2
import numpy as np
import shapely

from remp_robot.geometry.collision import CollisionModel
from remp_robot.geometry.footprint import place_polygons

RES_M = 0.005
PEAKS = 12  # free-region centres tried
MIN_SEPARATION_M = 0.03
HEADINGS = 8  # evenly spaced headings tried at each centre, besides the current and goal ones


class FreeSpace:
    """Free-region analysis for one scene (cheap: one distance transform per query)."""

    def __init__(self, model: CollisionModel, res: float = RES_M):
        self.model = model
        self.res = res
        self.nx = int(math.ceil(model.width / res))
        self.ny = int(math.ceil(model.depth / res))
        self.margin = float(model.rules.margin_m)
        self.centroids = model.centroids

    def _mask(self, polys, keep_clear) -> np.ndarray:
        """1 where the table is free (pixel centres at ((c + 0.5) res, (r + 0.5) res))."""
        mask = np.ones((self.ny, self.nx), np.uint8)
        geoms = [p.buffer(self.margin + self.res) for p in polys] + [g.buffer(self.res) for g in keep_clear]
        for g in geoms:
            for p in getattr(g, "geoms", [g]):
                if p.is_empty or p.geom_type != "Polygon":
                    continue
                pts = np.asarray(p.exterior.coords) / self.res - 0.5
                cv2.fillPoly(mask, [np.round(pts * 16).astype(np.int32)], 0, lineType=cv2.LINE_8, shift=4)
        mask[0, :] = mask[-1, :] = 0  # the table's edge
        mask[:, 0] = mask[:, -1] = 0
        return mask

    def centres(self, polys, keep_clear) -> tuple[np.ndarray, np.ndarray]:
        """Centres ``(k, 2)`` of the largest free regions and their clearance (m), largest first."""
        dist = cv2.distanceTransform(self._mask(polys, keep_clear), cv2.DIST_L2, 5)
        peak = (dist > 0) & (dist >= cv2.dilate(dist, np.ones((5, 5), np.uint8)))
        r, c = np.nonzero(peak)
        if len(r) == 0:
            return np.zeros((0, 2)), np.zeros(0)
        d = dist[r, c]
        order = np.argsort(-d, kind="stable")
        pts = np.column_stack([(c[order] + 0.5) * self.res, (r[order] + 0.5) * self.res])
        d = d[order] * self.res
        keep: list[int] = []
        for k in range(len(pts)):  # greedy: strongest peaks, well apart
            if all(np.hypot(*(pts[k] - pts[q])) >= MIN_SEPARATION_M for q in keep):
                keep.append(k)
                if len(keep) >= PEAKS:
                    break
        return pts[keep], d[keep]

    def buffer_poses(self, state: np.ndarray, j: int, avoid=(), goals_to_keep=(), count: int = 8,
                     polys: np.ndarray | None = None) -> np.ndarray:
        """Up to ``count`` valid poses ``(k, 3)`` for object ``j`` in the largest free regions.

        ``avoid``: regions the pose must keep clear (e.g. a blocked push's corridor);
        ``goals_to_keep``: regions kept clear when possible (other objects' goals)."""
        model = self.model
        polys = model.polygons(state) if polys is None else polys
        others = [polys[k] for k in range(model.n) if k != j]
        avoid = [g for g in avoid if g is not None and not g.is_empty]
        region = shapely.union_all(avoid) if avoid else None
        goal_theta = float(model.scene.objects[j].goal[2])
        headings = np.concatenate([[state[j, 2], goal_theta],
                                   state[j, 2] + np.arange(1, HEADINGS) * (2 * math.pi / HEADINGS)])
        cx, cy = self.centroids[j]
        for keep_clear in (list(avoid) + list(goals_to_keep), list(avoid)):
            pts, _ = self.centres(others, keep_clear)
            if len(pts) == 0:
                continue
            c, s = np.cos(headings), np.sin(headings)
            # the footprint's centroid on each centre, at each heading
            px = pts[:, None, 0] - (c[None] * cx - s[None] * cy)
            py = pts[:, None, 1] - (s[None] * cx + c[None] * cy)
            cand = np.column_stack([px.ravel(), py.ravel(), np.broadcast_to(headings, px.shape).ravel()])
            ok = model.valid_poses(state, j, cand, polys=polys)
            cand = cand[ok]
            if region is not None and len(cand):
                placed = place_polygons(model.local[j], cand)
                cand = cand[~shapely.dwithin(region, placed, max(self.margin, 1e-6))]
            if len(cand):
                # one pose per centre (the first heading that fits), in centre order
                _, first = np.unique(np.round(cand[:, :2] / MIN_SEPARATION_M), axis=0, return_index=True)
                return cand[np.sort(first)][:count]
        return np.zeros((0, 3))
