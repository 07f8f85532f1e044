"""The simulated Crazyflie (firmware services + flight model), its cflib link driver
(``sim://``), its UDP server (``udp://``, as CrazySim) and the lockstep clock."""
from .crazyflie import SimCrazyflie, OpenSpace, World
from .link import register, install

__all__ = ["SimCrazyflie", "OpenSpace", "World", "register", "install"]
