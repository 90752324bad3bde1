"""The world the vehicles share: where they are in one frame, how close they come to each
other, and when they collide, with each other or with the ground.

Pure: it takes each vehicle's state at a control step (`sitl.plant.PlantState`, in the
vehicle's own local ENU frame about its own home) and returns typed events. The plant process
(sitl/app.py) reports them (a line on stderr, a STATUSTEXT on the truth output, a counter in
--stats) and publishes the distances.

- World frame: vehicle 0's local ENU frame. Vehicle i's position in it is its home's offset
  (quadcommon.instances.world_offsets_enu) plus its local position.
- A vehicle is a sphere of the airframe's radius (quadcommon.airframe.Airframe.radius_m: rotor
  arm plus propeller). Two vehicles are in contact while their centres are closer than twice
  that; a `Contact` event is reported when a contact begins, and a pair counts as apart again
  only once it is RELEASE_M further away, so that a graze does not report every step.
- A `GroundImpact` is a touchdown faster than IMPACT_SPEED_M_S (the plant records each
  touchdown's descent speed, `sitl.plant.Plant.touchdown_m_s`, at the physics step it happens).
  Ordinary landings (PX4's MPC_LAND_SPEED is 0.7 m/s) stay well below it.
- Detection only: the vehicles' physics is not changed by a contact (they pass through each
  other). That is what a test or a swarm algorithm needs to know; a collision response would
  need a contact model this plant does not have.
"""
from __future__ import annotations

import math
from typing import NamedTuple

IMPACT_SPEED_M_S = 2.0          # a touchdown faster than this is a crash, not a landing
RELEASE_M = 0.05                # hysteresis: a contact ends only this far beyond the touching distance


class Contact(NamedTuple):
    """Vehicles a < b began to touch at t_s, their centres distance_m apart."""
    t_s: float
    a: int
    b: int
    distance_m: float


class GroundImpact(NamedTuple):
    """Vehicle hit the ground at t_s, descending at speed_m_s."""
    t_s: float
    vehicle: int
    speed_m_s: float


class World:
    """offsets_enu: each vehicle's home in the world frame (m); radius_m: the airframe's."""

    def __init__(self, offsets_enu, radius_m: float, impact_speed_m_s: float = IMPACT_SPEED_M_S):
        if not (math.isfinite(radius_m) and radius_m > 0.0):
            raise ValueError(f"the vehicle radius must be a positive number of metres, got {radius_m!r}")
        self.offsets = tuple(tuple(o) for o in offsets_enu)
        self.n = len(self.offsets)
        self.touch_m = 2.0 * radius_m
        self.impact_speed_m_s = impact_speed_m_s
        self.nearest_m = [math.inf] * self.n        # distance to the nearest other vehicle, now
        self.closest_m = [math.inf] * self.n        # ... and the least it has been
        self.contacts = 0
        self.impacts = [0] * self.n
        self._touching: set[tuple[int, int]] = set()

    def touchdown(self, t_s: float, vehicle: int, speed_m_s: float) -> GroundImpact | None:
        """A vehicle touched the ground at speed_m_s: the impact, if it was one."""
        if speed_m_s <= self.impact_speed_m_s:
            return None
        self.impacts[vehicle] += 1
        return GroundImpact(t_s, vehicle, speed_m_s)

    def update(self, t_s: float, states) -> list:
        """Every vehicle's state at one step (in vehicle order): the distances between them,
        and the contacts that began at this step."""
        n, off = self.n, self.offsets
        pos = []
        for o, s in zip(off, states):
            p = s.pos_enu_m
            pos.append((o[0] + p[0], o[1] + p[1], o[2] + p[2]))
        nearest = [math.inf] * n
        touch, release = self.touch_m, self.touch_m + RELEASE_M
        touching = self._touching
        events = []
        for a in range(n):
            pa = pos[a]
            for b in range(a + 1, n):
                pb = pos[b]
                dx, dy, dz = pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]
                d = math.sqrt(dx * dx + dy * dy + dz * dz)
                if d < nearest[a]:
                    nearest[a] = d
                if d < nearest[b]:
                    nearest[b] = d
                if d < touch:
                    if (a, b) not in touching:
                        touching.add((a, b))
                        self.contacts += 1
                        events.append(Contact(t_s, a, b, d))
                elif d > release and touching:
                    touching.discard((a, b))
        self.nearest_m = nearest
        closest = self.closest_m
        for i, d in enumerate(nearest):
            if d < closest[i]:
                closest[i] = d
        return events
