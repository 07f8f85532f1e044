"""The simulated Crazyflie (firmware services + flight model), its cflib link driver
(``sim://``), its UDP server (``udp://``, as CrazySim) and the lockstep clock."""
import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering; must precede importing mujoco

from .crazyflie import SimCrazyflie, OpenSpace, World
from .link import register, install

__all__ = ["SimCrazyflie", "OpenSpace", "World", "register", "install"]
