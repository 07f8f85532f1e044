"""groundstation: fly a Crazyflie 2.x indoors on its own, or its simulated twin."""
__version__ = "0.1.0"
