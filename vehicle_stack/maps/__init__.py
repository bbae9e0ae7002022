"""The prior road-grade map p(s) of grade-map localization.

- :mod:`~vehicle_stack.maps.grade_map`: :class:`GradeMap`, the lookup (grade, its slope and
  the altitude at a distance s along the road) that the estimator, the planner and the
  controller's preview use.  Pure numpy, light to import.
- :mod:`~vehicle_stack.maps.builder`: building a map from a recorded GPS track
  (:func:`map_from_track`, with its repairs of real tracks and their :class:`TrackReport`)
  or an along-road altitude profile (:func:`map_from_altitude`), or from a file
  (:func:`build_map_report`: ``vehicle-stack map build``).
- :mod:`~vehicle_stack.maps.repairs`: the builder's repairs of real tracks (corrupt
  coordinates, standstills, a held altitude, altitude readings no road can join).
- :mod:`~vehicle_stack.maps.geodesy`: WGS84 geodesic and mean-sphere distances.
- :mod:`~vehicle_stack.maps.tracks`: reading GPX and CSV tracks.

A finished map is read and written by :mod:`vehicle_stack.io.map_files`.
"""
