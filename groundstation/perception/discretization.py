"""Distance discretizations of the NSIDORA paper (Eq. 1–3) and the two decoders (DORN's and
the paper's penalty decoder, Eq. 10), in one small module.

K intervals [D_k, D_{k+1}) with thresholds D_0 < D_1 < … < D_K, built in the offset space
d* = d + Δ (the paper shifts every distance so that d_L + Δ = 1 before taking logs):

- UD   (Eq. 1): D_i = D_0 + (D_K − D_0)·i/K.
- SID  (Eq. 2): D_i = exp(log D_0 + i/K · log(D_K/D_0)) (the printed exponent lacks the ``i``).
- NUD: a danger class [D_0, d_L), a safe class [d_H, D_K], and K−2 *uniform* decision intervals.
- NSID (Eq. 3): the same danger and safe classes, and K−2 decision intervals *uniform in log
  space* between d_L and d_H: fine near the drone, coarser further out.

Defaults for a Crazyflie indoors: d_L = 0.5 m (below it the drone must stop: at 0.6 m/s and a
0.25 s velocity lag it needs about 0.3 m to stop, plus its 7 cm radius and margin); d_H = 2 m,
not the 3 m first suggested: a window's label is the *nearest* surface over its columns, and
the centre window's edge rays (±22.5°) meet the walls of a 2 m corridor 2.6 m away, so with
d_H = 3 m the safe class would almost never occur while flying down a corridor — with 2 m,
"safe" means "the corridor ahead is clear" (and at 0.6 m/s, 2 m is over 3 s away); D_K = 10 m
(farther than any corridor view needs); K = 15 as in the paper (13 decision classes, each
about 11 % wider than the last: 6 cm at 0.5 m, 18 cm at 2 m); Δ = 1 − d_L = 0.5 m so that
d_L* = 1 as in the paper.

Labels: K−1 binary targets per window, l^k = 1(y ≥ D_{k+1}) for k = 0 … K−2 — the thresholds
that separate intervals. (The paper writes K outputs per window; its first, P(y ≥ D_0), is 1
for every distance and carries nothing, so the network has the K−1 informative ones.)
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

STRATEGIES = ("nsid", "nud", "sid", "ud")


@dataclass(frozen=True)
class Discretization:
    strategy: str = "nsid"
    K: int = 15
    d_low: float = 0.5  # d_L, m: below it, the danger class
    d_high: float = 2.0  # d_H, m: from it on, the safe class
    D0: float = 0.0  # m
    DK: float = 10.0  # m
    offset: float | None = None  # Δ, m; default 1 − d_L (so that d_L + Δ = 1)

    def __post_init__(self):
        if self.strategy not in STRATEGIES:
            raise ValueError(f"strategy must be one of {', '.join(STRATEGIES)}")
        if self.K < 3:
            raise ValueError("K must be at least 3 (danger, one decision class, safe)")
        if not self.D0 < self.d_low < self.d_high < self.DK:
            raise ValueError("need D0 < d_low < d_high < DK")
        if self.D0 + self.delta <= 0:
            raise ValueError("D0 + offset must be positive (logs are taken)")

    @property
    def delta(self) -> float:
        return 1.0 - self.d_low if self.offset is None else self.offset

    @property
    def thresholds(self) -> np.ndarray:
        """D*_0 … D*_K in offset space (metres + Δ)."""
        K, d = self.K, self.delta
        lo, hi, d0, dk = self.d_low + d, self.d_high + d, self.D0 + d, self.DK + d
        i = np.arange(K + 1, dtype=float)
        if self.strategy == "ud":
            return d0 + (dk - d0) * i / K
        if self.strategy == "sid":
            return np.exp(math.log(d0) + i / K * math.log(dk / d0))
        inner = np.arange(1, K, dtype=float)  # i = 1 … K−1
        if self.strategy == "nsid":
            mid = np.exp(math.log(lo) + (inner - 1) / (K - 2) * math.log(hi / lo))
        else:  # nud
            mid = lo + (hi - lo) * (inner - 1) / (K - 2)
        return np.concatenate([[d0], mid, [dk]])

    @property
    def edges_m(self) -> np.ndarray:
        """The thresholds in metres."""
        return self.thresholds - self.delta

    @property
    def decision_classes(self) -> range:
        """Class indices of the decision area (for NSID/NUD: 1 … K−2)."""
        return range(1, self.K - 1)

    # -------------------------------------------------------------- distances ↔ classes
    def classify(self, d_m) -> np.ndarray:
        """Class index 0 … K−1 of each distance (clamped into [D_0, D_K])."""
        d = np.clip(np.asarray(d_m, dtype=float), self.D0, self.DK) + self.delta
        return np.clip(np.searchsorted(self.thresholds, d, side="right") - 1, 0, self.K - 1)

    def targets(self, d_m) -> np.ndarray:
        """The K−1 binary ordinal targets of each distance: 1(y ≥ D_{k+1})."""
        c = self.classify(d_m)
        return (np.arange(self.K - 1) < c[..., None]).astype(np.float32)

    def midpoints_m(self) -> np.ndarray:
        """Each class's representative distance: its interval's midpoint — except NSID's and
        NUD's safe class, an open-ended "at least d_H" (2–10 m), which stands for d_H itself:
        its midpoint (6 m) would make one misread decision frame cost more RMSE than a
        hundred good ones, and "at least 2 m" is what the controller needs to know."""
        t = self.thresholds
        mids = (t[:-1] + t[1:]) / 2 - self.delta
        if self.strategy in ("nsid", "nud"):
            mids[-1] = self.d_high
        return mids

    # -------------------------------------------------------------- decoders
    # numpy in, numpy out (torch tensors are accepted): the flight decodes one 3×(K−1) vector
    # per frame, where a torch op costs more than the arithmetic.
    @functools.cached_property
    def _mids32(self) -> np.ndarray:
        return self.midpoints_m().astype(np.float32)

    def decode_dorn(self, labels) -> np.ndarray:
        """DORN's decoder: count the thresholds passed, take that interval's midpoint."""
        count = np.clip(np.asarray(labels, dtype=np.float32).sum(-1).astype(int), 0, self.K - 1)
        return self._mids32[count]

    def decode_penalty(self, labels) -> np.ndarray:
        """The penalty decoder of Eq. 10, in this reading: starting from the first interval's
        midpoint, each passed threshold k adds the step to the next midpoint weighted by
        ω_k; ω_0 = 1 and ω_k = min(1, ω_{k−1}·u(l^{k−1})) with u(0) = ½, u(1) = 2 — the
        weight halves after each 0 and doubles (capped at 1) after each 1, so a 1 that
        follows 0s (an inconsistent prediction) counts less. The paper's ω_i uses u(l^i),
        under which a 1 would restore its own weight and nothing would be penalised; with the
        shift by one, a consistent label vector decodes exactly as DORN's does, so comparing
        the two isolates the handling of inconsistent predictions.

        Without a loop over k (the flight decodes every frame): log2 ω is a walk of ±1 held
        at or below 0, so log2 ω_k = c_k − max(0, c_0 … c_k) with c the running sum of the
        ±1 before step k; the steps are added one by one in float32 as the loop did."""
        passed = np.asarray(labels, dtype=np.float32) > 0.5
        mids = self._mids32
        steps = mids[1:] - mids[:-1]  # K−1 steps between midpoints
        walk = np.cumsum(np.where(passed, 1, -1), axis=-1)
        before = np.concatenate([np.zeros_like(walk[..., :1]), walk[..., :-1]], axis=-1)
        w = np.exp2(before - np.maximum.accumulate(np.maximum(before, 0), axis=-1)
                    ).astype(np.float32)
        terms = np.concatenate([np.broadcast_to(mids[0], passed.shape[:-1] + (1,)),
                                steps * passed * w], axis=-1)
        return np.cumsum(terms, axis=-1, dtype=np.float32)[..., -1]

    def decode_coral(self, probs) -> np.ndarray:
        """A rank-consistent head's probabilities fall with k: count those above ½."""
        return self.decode_dorn(np.asarray(probs) > 0.5)

    def decode(self, probs, decoder: str = "penalty") -> np.ndarray:
        """Distances (m) from P(y ≥ D_k) with the named decoder: penalty, dorn or coral."""
        probs = np.asarray(probs)
        if decoder == "penalty":
            return self.decode_penalty(probs > 0.5)
        if decoder in ("dorn", "coral"):
            return self.decode_dorn(probs > 0.5)
        raise ValueError(f"unknown decoder {decoder!r}: penalty, dorn or coral")
