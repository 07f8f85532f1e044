"""The simulated radio between the ground and the drone: what fault injection degrades.

A Crazyradio PA and the Crazyflie's nRF51 exchange packets with automatic acknowledgement and
retransmission (up to ``RETRIES`` retries per packet); cflib reports link quality from the
retries and declares the link lost after 100 consecutive packets without an ack. The radio
polls continuously (a null packet every ~2 ms when idle), so during an outage those 100 packets
take about ``LOSS_DECLARE_S``.

- ``loss``: chance that one transmission attempt is lost (each direction); a packet is lost
  only when every retry is too.
- ``delay_s``: one-way latency added in each direction (simulated time).
- ``down``: nothing gets through (an outage: out of range, radio unplugged).
"""
from __future__ import annotations

import collections
import random

RETRIES = 3
POLL_S = 0.002  # the radio's idle polling period
LOSS_DECLARE_PACKETS = 100
LOSS_DECLARE_S = LOSS_DECLARE_PACKETS * POLL_S  # 0.2 s of outage


class Radio:
    def __init__(self, seed: int = 0):
        self.rng = random.Random(seed * 7919 + 17)
        self.loss = 0.0
        self.delay_s = 0.0
        self.down = False
        self.down_since: float | None = None
        self._first_try = collections.deque(maxlen=100)  # recent attempts: first try acked?
        self.lost = 0
        self.consecutive_lost = 0

    def set_down(self, down: bool, t: float) -> None:
        self.down = down
        self.down_since = t if down else None
        if not down:
            self.consecutive_lost = 0

    def transmit(self) -> bool:
        """One packet's fate: True when some attempt got through."""
        if self.down:
            self._first_try.append(False)
            self.lost += 1
            self.consecutive_lost += 1
            return False
        if self.loss <= 0.0:
            self._first_try.append(True)
            self.consecutive_lost = 0
            return True
        for attempt in range(RETRIES + 1):
            if self.rng.random() >= self.loss:
                self._first_try.append(attempt == 0)
                self.consecutive_lost = 0
                return True
        self._first_try.append(False)
        self.lost += 1
        self.consecutive_lost += 1
        return False

    def quality(self) -> float:
        """Link quality as cflib shows it: % of recent packets acked at the first try."""
        if not self._first_try:
            return 100.0
        return 100.0 * sum(self._first_try) / len(self._first_try)

    def link_lost(self, t: float) -> bool:
        """Has the radio seen 100 packets in a row without an ack?"""
        if self.consecutive_lost >= LOSS_DECLARE_PACKETS:
            return True
        return self.down_since is not None and t - self.down_since >= LOSS_DECLARE_S
