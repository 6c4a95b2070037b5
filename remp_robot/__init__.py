"""remp-robot: tabletop rearrangement with multiple manipulation primitives (REMP).

The package is layered so that data flows one way::

    model  <-  geometry  <-  planning  <-  bench / cli

``model`` holds plain values (poses, objects, scenes, plans) and their file formats,
``geometry`` the footprints and collision tests, ``planning`` the push-path planner,
samplers, costs and the planners themselves.  Nothing in these layers imports a
simulator or a hardware driver.
"""

__version__ = "0.1.0"
