# An office floor: two long corridors joined by three cross corridors, 24 places.
name: office-floor
cruise_height: 1.1
ceiling: 2.8
places:
  - {id: reception, xy: [0.0, 0.0], aliases: ["front desk"]}
  - {id: a01, xy: [4.0, 0.0], aliases: ["office A1"]}
  - {id: a02, xy: [8.0, 0.0], aliases: ["office A2"]}
  - {id: a03, xy: [12.0, 0.0], aliases: ["office A3"]}
  - {id: a04, xy: [16.0, 0.0], aliases: ["office A4"]}
  - {id: a05, xy: [20.0, 0.0], aliases: ["office A5"]}
  - {id: a06, xy: [24.0, 0.0], aliases: ["office A6"]}
  - {id: a07, xy: [28.0, 0.0], aliases: ["office A7"]}
  - {id: a08, xy: [32.0, 0.0], aliases: ["office A8"]}
  - {id: a09, xy: [36.0, 0.0], aliases: ["office A9"]}
  - {id: a10, xy: [40.0, 0.0], aliases: ["office A10"]}
  - {id: b00, xy: [0.0, 12.0], aliases: ["office B0"]}
  - {id: b01, xy: [4.0, 12.0], aliases: ["office B1"]}
  - {id: b02, xy: [8.0, 12.0], aliases: ["office B2"]}
  - {id: b03, xy: [12.0, 12.0], aliases: ["office B3"]}
  - {id: b04, xy: [16.0, 12.0], aliases: ["office B4"]}
  - {id: b05, xy: [20.0, 12.0], aliases: ["office B5"]}
  - {id: b06, xy: [24.0, 12.0], aliases: ["office B6"]}
  - {id: b07, xy: [28.0, 12.0], aliases: ["office B7"]}
  - {id: b08, xy: [32.0, 12.0], aliases: ["office B8"]}
  - {id: b09, xy: [36.0, 12.0], aliases: ["office B9"]}
  - {id: b10, xy: [40.0, 12.0], aliases: ["office B10"]}
  - {id: mid, xy: [20.0, 6.0], aliases: ["coffee corner"]}
  - {id: server, xy: [44.0, 6.0], aliases: ["server room"]}
corridors:
  - {between: [reception, a01], width: 2.0}
  - {between: [a01, a02], width: 2.0}
  - {between: [a02, a03], width: 2.0}
  - {between: [a03, a04], width: 2.0}
  - {between: [a04, a05], width: 2.0}
  - {between: [a05, a06], width: 2.0}
  - {between: [a06, a07], width: 2.0}
  - {between: [a07, a08], width: 2.0}
  - {between: [a08, a09], width: 2.0}
  - {between: [a09, a10], width: 2.0}
  - {between: [b00, b01], width: 2.0}
  - {between: [b01, b02], width: 2.0}
  - {between: [b02, b03], width: 2.0}
  - {between: [b03, b04], width: 2.0}
  - {between: [b04, b05], width: 2.0}
  - {between: [b05, b06], width: 2.0}
  - {between: [b06, b07], width: 2.0}
  - {between: [b07, b08], width: 2.0}
  - {between: [b08, b09], width: 2.0}
  - {between: [b09, b10], width: 2.0}
  - {between: [reception, b00], width: 1.8}
  - {between: [a05, mid], width: 1.8}
  - {between: [mid, b05], width: 1.8}
  - {between: [a10, server], width: 1.6}
  - {between: [server, b10], width: 1.6}
rooms:
  - {around: mid, size: [4.0, 4.0]}
  - {around: server, size: [3.0, 3.0]}
people:
  - path: [[2.0, 0.0], [20.0, 0.0], [20.0, 6.0]]
    speed: 1.0
