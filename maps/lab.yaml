# The lab corridor of the thesis (its Figure 2.6): one long corridor with offices on it,
# a side corridor up to room 235 ("Stefan's office").
name: lab-50-20
cruise_height: 1.0
ceiling: 2.6
places:
  - {id: dock, xy: [0.0, 0.0], aliases: ["home", "charging pad"]}
  - {id: room231, xy: [4.0, 0.0], aliases: ["room 231", "printer room"]}
  - {id: room233, xy: [9.0, 0.0], aliases: ["room 233", "kitchen"]}
  - {id: junction, xy: [14.0, 0.0], aliases: ["corridor junction"]}
  - {id: room235, xy: [14.0, 6.0], aliases: ["room 235", "Stefan's office"]}
  - {id: room237, xy: [20.0, 0.0], aliases: ["room 237", "meeting room"]}
  - {id: stairs, xy: [26.0, 0.0], aliases: ["staircase"]}
corridors:
  - {between: [dock, room231], width: 2.0}
  - {between: [room231, room233], width: 2.0}
  - {between: [room233, junction], width: 2.0}
  - {between: [junction, room235], width: 1.6}
  - {between: [junction, room237], width: 2.0}
  - {between: [room237, stairs], width: 2.0}
rooms:
  - {around: room235, size: [4.0, 3.0]}
  - {around: dock, size: [2.5, 2.5]}
obstacles:
  - box: {min: [6.2, -0.95], max: [6.8, -0.35]}
    height: 1.4
people:
  - path: [[2.0, 0.0], [12.0, 0.0]]
    speed: 1.1
