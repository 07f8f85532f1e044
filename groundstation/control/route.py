"""Following a route leg by leg on the position estimate: where along the current leg the
drone is, how far it is off the leg's centre line, and when a leg is done."""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..planner import Leg, Route

LEG_DONE_M = 0.25  # a leg is done this close (along it) to its end


@dataclass(frozen=True, slots=True)
class Progress:
    leg: int  # index of the current leg
    along: float  # m travelled along it
    cross: float  # m off its centre line, left positive
    left_on_leg: float  # m to its end
    left_total: float  # m to the goal along the route
    heading: float  # rad, the leg's direction


class RouteFollower:
    def __init__(self, route: Route):
        if not route.legs:
            raise ValueError("an empty route has nothing to follow")
        self.route = route
        self.leg = 0

    @property
    def current(self) -> Leg:
        return self.route.legs[self.leg]

    @property
    def last_leg(self) -> bool:
        return self.leg == len(self.route.legs) - 1

    def turn_after(self) -> float:
        """Turn angle (rad, absolute) at the end of the current leg; 0 on the last one."""
        if self.last_leg:
            return 0.0
        a, b = self.current, self.route.legs[self.leg + 1]
        h0 = _heading(a)
        h1 = _heading(b)
        return abs(wrap(h1 - h0))

    def update(self, x: float, y: float) -> Progress:
        p = self._progress(x, y)
        while p.left_on_leg < LEG_DONE_M and not self.last_leg:
            self.leg += 1
            p = self._progress(x, y)
        return p

    def _progress(self, x: float, y: float) -> Progress:
        leg = self.current
        x0, y0 = leg.start.xy
        h = _heading(leg)
        ux, uy = math.cos(h), math.sin(h)
        along = (x - x0) * ux + (y - y0) * uy
        cross = -(x - x0) * uy + (y - y0) * ux
        left = leg.length - along
        rest = sum(lg.length for lg in self.route.legs[self.leg + 1:])
        return Progress(self.leg, along, cross, left, max(left, 0.0) + rest, h)


def _heading(leg: Leg) -> float:
    (x0, y0), (x1, y1) = leg.start.xy, leg.end.xy
    return math.atan2(y1 - y0, x1 - x0)


def wrap(a: float) -> float:
    """Angle wrapped to [-π, π)."""
    return (a + math.pi) % (2 * math.pi) - math.pi
