"""coid.sim: the CAD simulator (SUMO traffic, Open3D ray-cast RGB-D); it only makes data.

Modules: ``scenes`` (the five intersections as SUMO networks), ``street`` (their 3D scenery),
``meshes`` (procedural road users), ``traffic`` (libsumo episodes and the two connected
vehicles), ``render`` (ray casting), ``sensor`` (detections and observations from the rays,
through ``coid.observation``), ``gnss`` (pose noise), ``generate`` (sharded, resumable
datasets), ``synthetic`` (the numpy-only street scenes of the demo and the tests), ``cli``
(``coid simulate``). Everything but ``gnss`` and ``synthetic`` needs the ``sim`` extra; see
docs/sim.md.
"""
