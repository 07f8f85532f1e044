"""How fast what is ahead sweeps across the picture while the drone slides sideways.

NSIDORA reads a box face that fills the frame from its look alone, and misreads it steadily:
in `eval missions` the drone slid across in front of box faces 0.1–0.3 m off that it read at
0.5–2.0 m, and crept into them (seed 1 missions 18 and 33 without walkers; docs/NOTES.md).
Sliding sideways at ``v`` makes a surface ``r`` ahead sweep across the picture at ``v / r``
radians a second (plus the drone's own turn rate), however it looks: the motion parallax that
looming (``looming.py``) is to flying forward.

The sweep of the centre window is measured by phase correlation (``cv2.phaseCorrelate``, with
a Hann window) between consecutive frames, on the middle half of the columns and the middle
third of the rows: the band at the camera's height that NSIDORA's labels are taken along (the
floor below sweeps faster, being nearer). Frames where the match is weak (a plain wall, a torn
frame) or the shift too large to be one surface give none. The controller, which knows its
own sideways speed and turn rate at the frames' times, makes a distance of it
(``parallax_distance``; ``control/closing.py``). ``SideSweeps`` measures the side windows'
bands the same way (``--side-parallax``): off the axis, at bearing b, a point r away sweeps
at (left speed cos b − forward speed sin b) / r.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from . import ObstacleModel, WithCue


@dataclass(frozen=True)
class ParallaxConfig:
    scale: float = 0.5  # the picture is matched at this scale
    hfov_deg: float = 90.0  # the camera's
    min_match: float = 0.5  # the bands' correlation, one moved onto the other, below this: none
    min_contrast: float = 2.0  # a band's standard deviation below this (levels): nothing to match
    max_shift: float = 0.3  # shifted more than this fraction of the band's width: no sweep
    max_dt_s: float = 0.2  # frames further apart than this are not compared
    columns: tuple[float, float] = (0.25, 0.75)  # the window's columns, fractions of the width


class Parallax:
    """Feed frames in order; ``update`` returns how fast the centre window's content moves
    right in the picture (rad/s, the bearing's rate of fall) or None."""

    def __init__(self, config: ParallaxConfig = ParallaxConfig()):
        self.cfg = config
        self._prev: tuple[float, np.ndarray] | None = None
        self._hann: np.ndarray | None = None

    def _band(self, image: np.ndarray) -> np.ndarray:
        g = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
        g = cv2.resize(g, None, fx=self.cfg.scale, fy=self.cfg.scale, interpolation=cv2.INTER_AREA)
        h, w = g.shape
        rows = h // 3 & ~1  # (an odd count biases phaseCorrelate's sub-pixel peak by half a pixel)
        c0, c1 = (round(f * w) for f in self.cfg.columns)
        return g[h // 3:h // 3 + rows, c0:c1].astype(np.float32)

    def update(self, t: float, image: np.ndarray) -> float | None:
        cur = self._band(image)
        prev, self._prev = self._prev, (t, cur)
        if prev is None or prev[1].shape != cur.shape or not 0 < t - prev[0] <= self.cfg.max_dt_s \
                or min(prev[1].std(), cur.std()) < self.cfg.min_contrast:
            return None
        if self._hann is None or self._hann.shape != cur.shape:
            self._hann = cv2.createHanningWindow(cur.shape[::-1], cv2.CV_32F)
        (dx, dy), _ = cv2.phaseCorrelate(prev[1], cur, self._hann)
        # The peak's height says little in a band this small (two unrelated pictures reach
        # 0.4 one time in a hundred): the match itself is checked, and its sub-pixel part
        # (phaseCorrelate's is off by a quarter pixel in noise) refined on the gradients.
        h, w = cur.shape
        if abs(dx) > self.cfg.max_shift * w or abs(dy) > self.cfg.max_shift * h:
            return None
        a, b = _overlap(prev[1], cur, round(dx), round(dy))
        if _correlation(a, b) < self.cfg.min_match:
            return None
        dx = round(dx) + _residual_shift(a, b)
        half_fov = math.radians(self.cfg.hfov_deg) / 2
        focal = image.shape[1] * self.cfg.scale / 2 / math.tan(half_fov)  # pixels of the band
        return float(dx / focal / (t - prev[0]))


def _overlap(a: np.ndarray, b: np.ndarray, dx: int, dy: int) -> tuple[np.ndarray, np.ndarray]:
    """Where ``a`` moved ``dx`` right and ``dy`` down lies on ``b``: the two parts."""
    h, w = a.shape
    return (a[max(0, -dy):h - max(0, dy), max(0, -dx):w - max(0, dx)],
            b[max(0, dy):h - max(0, -dy), max(0, dx):w - max(0, -dx)])


def _correlation(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a - a.mean(), b - b.mean()
    den = math.sqrt(float((a * a).sum() * (b * b).sum()))
    return float((a * b).sum() / den) if den > 0 else 0.0


def _residual_shift(a: np.ndarray, b: np.ndarray) -> float:
    """Pixels ``b`` lies further right than ``a`` (under one): least squares on the
    brightness gradients (one Lucas–Kanade step, across only)."""
    g = np.gradient(0.5 * (a + b), axis=1)
    den = float((g * g).sum())
    return float(-(g * (b - a)).sum() / den) if den > 0 else 0.0


class WithParallax(WithCue):
    """``model``'s distances, stamped with the centre window's sweep (``sweep``, rad/s; None
    when unknown)."""
    field = "sweep"

    def __init__(self, model: ObstacleModel, config: ParallaxConfig = ParallaxConfig()):
        super().__init__(model, Parallax(config))


class SideSweeps:
    """The sweeps of the left and right windows (their halves of the picture), as
    :class:`Parallax` measures the centre's: ``update`` returns (left, right), rad/s of the
    picture's pixels over the focal length (None where unknown)."""

    def __init__(self, config: ParallaxConfig = ParallaxConfig()):
        self._sides = (Parallax(replace(config, columns=(0.0, 0.5))),
                       Parallax(replace(config, columns=(0.5, 1.0))))

    def update(self, t: float, image: np.ndarray) -> tuple[float | None, float | None]:
        return self._sides[0].update(t, image), self._sides[1].update(t, image)


class WithSideParallax(WithCue):
    """``model``'s distances, stamped with the side windows' sweeps (``side_sweeps``)."""
    field = "side_sweeps"

    def __init__(self, model: ObstacleModel, config: ParallaxConfig = ParallaxConfig()):
        super().__init__(model, SideSweeps(config))


SIDE_BEARING = math.atan(0.5)  # rad: the middle of a side window (a quarter of the width in)


def parallax_distance(sweep: float | None, left_m_s: float, turn_rad_s: float,
                      min_speed_m_s: float = 0.1, min_rate: float = 0.1,
                      max_turn_rad_s: float = 0.25, forward_m_s: float = 0.0,
                      bearing_rad: float = 0.0) -> float:
    """Metres to what sweeps across the centre window: sideways speed (m/s, left positive)
    over the sweep left after the turn (rad/s, counter-clockwise positive) is taken out; inf
    when unknown, too slow a slide, a sweep the wrong way (something moving of its own), or
    too fast a turn: the turn comes from poses stamped when they arrive, not when the frame
    was taken, and at 45°/s the part of it left in (a quarter of a radian a second) read a
    wall 1.4 m off at 0.48 m (`eval missions --no-walkers` seed 1 mission 6)."""
    # Off the axis, at bearing b (left positive), a point r away moves across the view at
    # (left cos b - forward sin b) / r, and a pixel there spans cos² b of the axis's angle.
    across = left_m_s * math.cos(bearing_rad) - forward_m_s * math.sin(bearing_rad)
    if sweep is None or abs(across) < min_speed_m_s or abs(turn_rad_s) > max_turn_rad_s:
        return math.inf
    rate = (sweep * math.cos(bearing_rad) ** 2 - turn_rad_s) * math.copysign(1.0, across)
    if rate < min_rate:
        return math.inf
    return abs(across) / rate
