# An L-shaped office, about 6 m x 5.5 m: a room shape and floor layout unlike
# paper_room, for checking that a calibration does not depend on one room.
# Lino in the west wing, carpet2 in the rest, meeting along a slanted line.
# Units: metres, world frame. Obstacles are what the lasers see besides walls.
name: l_office
description: L-shaped 6 m x 5.5 m office, lino (west) and carpet2 (east), slanted boundary
room: [[0.0, 0.0], [6.0, 0.0], [6.0, 3.0], [3.0, 3.0], [3.0, 5.5], [0.0, 5.5]]
obstacles:
  - {name: desk, polygon: [[4.7, 0.0], [6.0, 0.0], [6.0, 0.7], [4.7, 0.7]]}
  - {name: shelf, polygon: [[0.0, 4.6], [0.35, 4.6], [0.35, 5.5], [0.0, 5.5]]}
  - {name: pillar, centre: [1.5, 3.9], radius: 0.15}
  - {name: bin, centre: [5.75, 2.75], radius: 0.18}
regions:
  - label: lino
    material: lino
    polygon: [[0.0, 0.0], [2.6, 0.0], [1.8, 5.5], [0.0, 5.5]]
  - label: carpet2
    material: carpet2
    polygon: [[2.6, 0.0], [6.0, 0.0], [6.0, 3.0], [3.0, 3.0], [3.0, 5.5], [1.8, 5.5]]
