"""A person seen near does not vanish.

The person detector loses people as they come close (cut by the picture, turned sideways,
blurred), and NSIDORA reads a person 0.2–0.6 m ahead as 0.9–1.9 m. So the frame after the
detector's last box often reads the way clear, and the drone speeds up into the person it was
slowing down for (`eval missions`, mission 39, 1-based: flagged 0.73 m ahead, the next frame
read 1.91 m with no box, the drone went from 0.16 to 0.62 m/s and the walker, who had stepped
aside to the side the drone had chosen, was hit 0.8 s later).

Each window where a person was seen nearer than ``near_m`` keeps that distance (and its
person flag) for ``hold_s`` after: the reading handed on is the nearer of the new one and the
held one. Nothing is held that was not seen as a person, and not for long: a person walks on
or steps aside, and a box or wall is the closing memory's business (``closing.py``).
"""
from __future__ import annotations

import math
from dataclasses import replace

from ..types import WindowDistances


class PersonHold:
    def __init__(self, hold_s: float = 1.0, near_m: float = 1.5):
        self.hold_s, self.near_m = hold_s, near_m
        self._held = [(-math.inf, math.inf)] * 3  # (t seen, m) per window

    def __call__(self, d: WindowDistances | None) -> WindowDistances | None:
        if d is None:
            return None
        values, people = list(d.as_tuple()), list(d.people)
        for k in range(3):
            if people[k] and values[k] < self.near_m:
                self._held[k] = (d.t, values[k])
            t, held = self._held[k]
            if d.t - t < self.hold_s and held < values[k]:
                values[k], people[k] = held, True
        return replace(d, left=values[0], centre=values[1], right=values[2],
                       people=(people[0], people[1], people[2]))
