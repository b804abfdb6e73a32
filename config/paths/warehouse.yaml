# A warehouse-style route: aisles joined by right-angle corners [m], untimed (the package
# times it under the base's limits).  The corners are rounded by arcs of corner_radius
# (default 0.5 m; smaller where a segment is short), then the C2 spline smooths the joins.
frame_id: odom
waypoints:
  - {x: 0.0, y: 0.0}
  - {x: 6.0, y: 0.0}
  - {x: 6.0, y: 3.0}
  - {x: 1.0, y: 3.0}
  - {x: 1.0, y: 6.0}
  - {x: 8.0, y: 6.0}
  - {x: 8.0, y: 1.5}
