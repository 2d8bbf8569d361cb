"""The lab as a 3D scene (:mod:`.scene`), in Foxglove's JSON scene messages (:mod:`.foxglove_json`): drawn live in
the browser by :mod:`groundstation.view` and written into every run's recording for Foxglove's 3D panel."""
