"""How fast what is ahead grows in the picture: time to contact from two frames.

NSIDORA reads a box face that fills the frame from the look of one picture, and a plain face
near the camera looks the same at 0.2 m as at 0.8 m: in `eval missions` the drone crept into
faces read at 0.6–0.8 m all the way in (missions 42 and 58, 1-based). Flying toward a surface
makes it grow in the picture, and how fast it grows does not depend on how it looks: a point
at image position (x, y) moves outward at (x, y) / τ, where τ is the time to contact, so the
distance is the forward speed times τ.

The rate 1/τ comes straight from the image gradients, without optical flow (Horn, Fang and
Masaki, "Time to Contact Relative to a Planar Surface", IEEE IV 2007): brightness constancy
``E_x u + E_y v + E_t = 0`` with the flow ``(u, v) = (a + x/τ, b + y/τ)`` (a growth about the
picture's centre plus a shift, which takes up small turns and slides) and a brightness offset
(the analog link's flicker) is linear in ``(a, b, 1/τ, offset)``; least squares over the
centre window's pixels gives the rate and its standard error. Frames where the fit is weak
(a plain wall, a torn frame) or the picture shifted too far between frames (a turn) give no
rate. Measured on rendered approaches to a box face (``groundstation bench looming``,
``docs/flight.md``): a median error of 0.01 m within 0.6 m at the creep speed (1 cm a frame);
it reads surfaces beside a corridor as further than they are, so it is only ever used to bring
a reading nearer. In the flight it is opt-in (``--looming``; ``control/closing.py``).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from . import ObstacleModel, WithCue


@dataclass(frozen=True)
class LoomingConfig:
    scale: float = 0.5  # the picture is fitted at this scale (noise and larger motions)
    blur_px: float = 1.5  # Gaussian blur before the fit, pixels of the scaled picture
    min_z: float = 8.0  # rate / its standard error below this: no rate
    max_align_px: float = 12.0  # the picture shifted more than this between frames: no rate
    max_shift_px: float = 1.5  # ... or more than this left after taking the shift out
    max_dt_s: float = 0.2  # frames further apart than this are not compared
    median_of: int = 3  # the rate handed on is the median of the last few (a torn frame)


class Looming:
    """Feed frames in order; ``update`` returns the growth rate of the centre window (1/s,
    positive when closing in) or None."""

    def __init__(self, config: LoomingConfig = LoomingConfig()):
        self.cfg = config
        self._prev: tuple[float, np.ndarray] | None = None
        self._rates: deque[float] = deque(maxlen=config.median_of)
        self._grid: tuple | None = None

    def _prepare(self, image: np.ndarray) -> np.ndarray:
        g = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
        g = cv2.resize(g, None, fx=self.cfg.scale, fy=self.cfg.scale,
                       interpolation=cv2.INTER_AREA).astype(np.float32)
        return cv2.GaussianBlur(g, (0, 0), self.cfg.blur_px)

    def update(self, t: float, image: np.ndarray) -> float | None:
        cur = self._prepare(image)
        prev, self._prev = self._prev, (t, cur)
        if prev is None or prev[1].shape != cur.shape or not 0 < t - prev[0] <= self.cfg.max_dt_s:
            self._rates.clear()
            return None
        # A turn shifts the whole picture, by more than the fit's linearisation takes (20°/s
        # is 3 pixels a frame at full size): the shift is measured first and taken out.
        (dx, dy), _ = cv2.phaseCorrelate(prev[1], cur)
        if math.hypot(dx, dy) > self.cfg.max_align_px:
            self._rates.clear()
            return None
        aligned = cv2.warpAffine(prev[1], np.float32([[1, 0, dx], [0, 1, dy]]),
                                 (cur.shape[1], cur.shape[0]), borderMode=cv2.BORDER_REPLICATE)
        rate = self._fit(aligned, cur, t - prev[0])
        if rate is None:
            self._rates.clear()
            return None
        self._rates.append(rate)
        return float(np.median(self._rates)) if len(self._rates) == self._rates.maxlen else None

    def _fit(self, a: np.ndarray, b: np.ndarray, dt: float) -> float | None:
        h, w = a.shape
        c0, c1 = w // 4, 3 * w // 4  # the centre window: the middle half of the columns
        if self._grid is None or self._grid[0] != (h, w):
            ys, xs = np.mgrid[2:h - 2, c0:c1].astype(np.float32)
            self._grid = ((h, w), xs - (w - 1) / 2, ys - (h - 1) / 2)
        _, xs, ys = self._grid
        mean = 0.5 * (a + b)
        ex = np.gradient(mean, axis=1)[2:-2, c0:c1]
        ey = np.gradient(mean, axis=0)[2:-2, c0:c1]
        et = (b - a)[2:-2, c0:c1]
        A = np.stack([ex.ravel(), ey.ravel(), (xs * ex + ys * ey).ravel(),
                      np.ones(ex.size, np.float32)], axis=1).astype(np.float64)
        r = -et.ravel().astype(np.float64)
        AtA = A.T @ A
        try:
            inv = np.linalg.inv(AtA)
        except np.linalg.LinAlgError:
            return None
        sol = inv @ (A.T @ r)
        res = r - A @ sol
        se = math.sqrt(max(res @ res / max(len(r) - 4, 1), 0.0) * inv[2, 2])
        if not se > 0 or abs(sol[2]) < self.cfg.min_z * se or \
                math.hypot(sol[0], sol[1]) > self.cfg.max_shift_px:
            return None
        return float(sol[2] / dt)


class WithLooming(WithCue):
    """``model``'s distances, stamped with the centre window's growth rate (``expansion``,
    1/s; None when unknown)."""
    field = "expansion"

    def __init__(self, model: ObstacleModel, config: LoomingConfig = LoomingConfig()):
        super().__init__(model, Looming(config))


def looming_distance(expansion: float | None, forward_m_s: float,
                     min_speed_m_s: float = 0.08) -> float:
    """Metres to what grows in the centre window: forward speed × time to contact (inf when
    unknown, not closing in, or too slow for the growth to mean anything)."""
    if expansion is None or expansion <= 0 or forward_m_s < min_speed_m_s:
        return math.inf
    return forward_m_s / expansion
