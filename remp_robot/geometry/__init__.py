"""Footprints, collision and containment tests (shapely 2, vectorised)."""
