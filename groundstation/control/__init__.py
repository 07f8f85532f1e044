"""From what the drone knows to what it should do: obstacle arbitration, route following, and
the flight controller that combines them into hover setpoints."""
