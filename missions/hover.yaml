# The simplest flight: take off to 1.5 m above home, hold there for 10 s, land.
# Positions are local ENU (x east, y north, z up) in metres from home.
name: hover
description: take off to 1.5 m, hold above home for 10 s, land
trajectory: waypoints
frame: local
takeoff_alt_m: 1.5
items:
  - {pos: [0, 0, 1.5], hold_s: 10}
  - {type: land}
