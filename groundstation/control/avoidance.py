"""Arbitration over the three obstacle distances (left, centre, right), as the indoor-drone
papers the NSIDORA work builds on do it: three zones on the centre distance.

- safe (centre ≥ ``safe``): cruise at full speed;
- decision (``danger`` ≤ centre < ``safe``): slow down in proportion to the distance (to a
  creep, never to a standstill) and steer toward the side with more room;
- danger (centre < ``danger``, or a side closer than ``side_danger``): hover (back off a
  little when very close) and turn and slide toward the freer side; a close side that
  would push the drone back toward what it is avoiding holds it where it is instead.

The side is chosen once when the drone leaves the safe zone and kept until it has been safe
for ``commit_s``: a person or box that slides from the centre window into a side window
would otherwise flip the choice and pull the drone back into it. That slide is always to
the side *not* chosen (the drone moves and turns away from the thing). So when the chosen
side's own window reads nearer than the other by ``switch_m`` for ``switch_s``, the choice
was wrong (made in a turn, or on a misread frame) and the side is switched: a box beside a
corridor's mouth, chosen toward as the drone came round the corner, was flown into that way.
Not at the edge of the room on the chosen side (the controller says when): there the chosen
side's window reads the wall the drone has moved to, and switching flew the drone back into
a box it was passing (mission 68, 1-based).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..types import WindowDistances

SAFE, DECISION, DANGER, BLIND = "safe", "decision", "danger", "blind"
BACK_OFF = -0.3  # of cruise speed, when something is closer ahead than ``Zones.back_off``


@dataclass(frozen=True)
class Zones:
    # m, centre distance below which the drone stops. The centre window's edge reaches
    # 0.45 tan 22.5° = 0.19 m to the side there: an obstacle's corner that far from the
    # drone's centre (0.07 m radius) no longer stops it once it has moved aside.
    danger: float = 0.45
    # m, centre distance from which it cruises. The centre window's edge rays (±22.5°) meet a
    # wall c metres to the side at 2.6 c: 1.5 m lets the drone fly 0.58 m from a wall
    # without the wall itself slowing it down.
    safe: float = 1.5
    side_danger: float = 0.35  # m, a side window this close pushes the drone away from it
    back_off: float = 0.35  # m, centre distance below which it backs away slowly
    creep: float = 0.25  # least fraction of cruise speed in the decision zone
    commit_s: float = 1.0  # s of safe flight before the chosen side is forgotten
    switch_m: float = 0.4  # m the chosen side must read nearer than the other ...
    switch_s: float = 0.3  # ... for this long before the side is switched


@dataclass(frozen=True, slots=True)
class Decision:
    zone: str
    speed_scale: float  # 0..1 of cruise speed (negative: back off)
    side: float  # +1 make room to the left, -1 to the right, 0 hold (or nothing to avoid)
    urgency: float  # 0..1, how hard to turn and slide


class Arbiter:
    def __init__(self, zones: Zones = Zones()):
        self.zones = zones
        self.side = 0.0
        self._safe_since: float | None = None
        self._wrong_since: float | None = None  # the chosen side reading the nearer since
        self._checked = 0.0  # the side _check_side last saw

    def decide(self, d: WindowDistances | None, now: float, max_age: float = 0.5,
               switch: bool = True) -> Decision:
        """``switch``: a wrong side may be switched now (see above)."""
        z = self.zones
        if d is None or now - d.t > max_age:
            return Decision(BLIND, 0.0, 0.0, 0.0)  # no fresh view ahead: do not move forward
        left, centre, right = d.as_tuple()
        if left < z.side_danger <= right or right < z.side_danger <= left:
            # Too close to one side: move away from it whatever the centre says — unless
            # that is back toward what the drone is already getting out of the way of. Then
            # it holds where it is, slowly, rather than trade one for the other.
            side = 1.0 if left > right else -1.0  # toward the side with more room
            scale = min(1.0, max(0.0, (centre - z.danger) / (z.safe - z.danger)))
            if centre < z.back_off:  # and close ahead too: back away while sliding aside
                scale = BACK_OFF
            if self.side not in (0.0, side):
                side, scale = 0.0, min(scale, z.creep)
            return Decision(DANGER if centre < z.danger else DECISION, scale, side, 1.0)
        if centre >= z.safe:
            self._wrong_since = None
            if self._safe_since is None:
                self._safe_since = now
            if now - self._safe_since >= z.commit_s:
                self.side = 0.0
            return Decision(SAFE, 1.0, 0.0, 0.0)
        self._safe_since = None
        if self.side == 0.0:
            self.side = 1.0 if left >= right else -1.0
        if switch:
            self._check_side(left, right, now)
        else:
            self._wrong_since = None
        if centre < z.danger:
            scale = BACK_OFF if centre < z.back_off else 0.0
            return Decision(DANGER, scale, self.side, 1.0)
        scale = (centre - z.danger) / (z.safe - z.danger)
        # A floor on the speed: the danger zone stops the drone anyway, and crawling at a few
        # cm/s past a corner at the edge of the centre window gains nothing.
        return Decision(DECISION, max(scale, z.creep), self.side, 1.0 - scale)

    def _check_side(self, left: float, right: float, now: float) -> None:
        """Switch a chosen side whose own window reads nearer than the other's (see above)."""
        chosen, other = (left, right) if self.side > 0 else (right, left)
        if self.side != self._checked:  # chosen afresh, or flipped by the controller
            self._checked, self._wrong_since = self.side, None
        if chosen < other - self.zones.switch_m:
            if self._wrong_since is None:
                self._wrong_since = now
            if now - self._wrong_since >= self.zones.switch_s:
                self.side, self._wrong_since = -self.side, None
                self._checked = self.side
        else:
            self._wrong_since = None
