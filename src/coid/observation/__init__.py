"""Observations built from what a vehicle's own sensors give: a camera frame (RGB-D) and any
detector's boxes (``camera.observe``, HOG appearance in ``hog``). It imports only ``data``; the
simulator and the face build on it."""
