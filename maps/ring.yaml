# A ring of corridors: two routes compete for the far corner; a short cut is narrower.
name: ring-16x10
cruise_height: 1.0
places:
  - {id: lobby, xy: [0.0, 0.0], aliases: ["entrance"]}
  - {id: west, xy: [0.0, 10.0]}
  - {id: north, xy: [8.0, 10.0]}
  - {id: northeast, xy: [16.0, 10.0], aliases: ["lab"]}
  - {id: east, xy: [16.0, 0.0]}
  - {id: south, xy: [7.0, 0.0]}
corridors:
  - {between: [lobby, west], width: 2.0}
  - {between: [west, north], width: 2.0}
  - {between: [north, northeast], width: 2.0}
  - {between: [lobby, south], width: 2.0}
  - {between: [south, east], width: 2.0}
  - {between: [east, northeast], width: 2.0}
  - {between: [south, north], width: 1.2}
rooms:
  - {around: northeast, size: [4.0, 4.0]}
