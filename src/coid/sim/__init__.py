"""coid.sim: the CAD simulator (SUMO traffic, Open3D ray-cast RGB-D) and the observation builder.

Modules: ``scenes`` (the five intersections as SUMO networks), ``street`` (their 3D scenery),
``meshes`` (procedural road users), ``traffic`` (libsumo episodes and the two connected
vehicles), ``render`` (ray casting), ``sensor`` (detections and observations from the rays),
``observe`` (``observe()``: any RGB-D frame and detector boxes -> Observation), ``hog`` (the CAD
feature), ``gnss`` (pose noise), ``generate`` (sharded, resumable datasets), ``view``, ``stats``,
``cli`` (``coid simulate`` / ``coid view``). Everything but ``observe``, ``hog`` and ``gnss``
needs the ``sim`` extra; see docs/sim.md.
"""
