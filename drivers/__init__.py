"""Hardware adapters behind small protocols (:mod:`drivers.protocols`).

- :mod:`drivers.ur` : Universal Robots arm over ``ur_rtde``.
- :mod:`drivers.v4l2` : V4L2 camera over OpenCV's ``CAP_V4L2`` backend.
- :mod:`drivers.sim` : a simulated cell (arm + rendering camera) implementing the same protocols.

Only the CLI (the composition root) and tests choose concrete drivers.
"""
