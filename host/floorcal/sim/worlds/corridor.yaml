# A long corridor, 12 m x 2.6 m, with three floors one after another along
# its length: lino (west), carpet2 (middle), marble (east). For calibrations
# over a long drive (e.g. finding each laser's time offset): the robot drives
# the corridor end to end many times. The lasers see 4 m, so in the middle
# they would see only the two long walls; the radiators, the cabinet, the
# shelf and the bin give every stretch something across the corridor too.
# Units: metres, world frame. Obstacles are what the lasers see besides walls.
name: corridor
description: 12 m x 2.6 m corridor, lino (west), carpet2 (middle), marble (east)
room: [[0.0, 0.0], [12.0, 0.0], [12.0, 2.6], [0.0, 2.6]]
obstacles:
  - {name: radiator_west, polygon: [[1.6, 0.0], [2.8, 0.0], [2.8, 0.12], [1.6, 0.12]]}
  - {name: cabinet, polygon: [[5.3, 2.15], [6.1, 2.15], [6.1, 2.6], [5.3, 2.6]]}
  - {name: radiator_east, polygon: [[8.7, 2.48], [9.9, 2.48], [9.9, 2.6], [8.7, 2.6]]}
  - {name: shelf, polygon: [[11.6, 0.0], [12.0, 0.0], [12.0, 0.9], [11.6, 0.9]]}
  - {name: bin, centre: [10.6, 0.3], radius: 0.18}
regions:
  - {label: lino, material: lino, polygon: [[0, 0], [4, 0], [4, 2.6], [0, 2.6]]}
  - {label: carpet2, material: carpet2, polygon: [[4, 0], [8, 0], [8, 2.6], [4, 2.6]]}
  - {label: marble, material: marble, polygon: [[8, 0], [12, 0], [12, 2.6], [8, 2.6]]}
