"""The picture's vertical strips and NSIDORA's three windows over them.

NSIDOR-Net's feature map is 8 columns wide; each column sees one eighth of the picture's width.
The left, centre and right windows are columns 0–3, 2–5 and 4–7, so a window's distance is the
nearest of its columns'. Labels, heads and the simulator share this one definition.
"""
from __future__ import annotations

import numpy as np

COLUMNS = 8
WINDOWS = ((0, 4), (2, 6), (4, 8))  # columns [c0, c1) of the left, centre, right windows


def windows_of(columns) -> tuple[float, float, float]:
    """Per-column distances (left to right, ``COLUMNS`` of them) → the three windows'."""
    columns = np.asarray(columns, dtype=float)
    return tuple(float(columns[c0:c1].min()) for c0, c1 in WINDOWS)
