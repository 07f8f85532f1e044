"""Errors a user can act on. Each carries the process exit code documented in the README and
in ``docs/safety.md``; the message is one line: what happened, what the drone did, what to do."""


class GroundstationError(Exception):
    """A problem with a one-line explanation that says what to fix."""
    exit_code = 1


class UsageError(GroundstationError):
    exit_code = 2


class ConnectError(GroundstationError):
    """No connection, the link lost or degraded, or telemetry stopped."""
    exit_code = 3


class PreflightError(GroundstationError):
    exit_code = 4


class FlightError(GroundstationError):
    """The flight failed: a crash, or another fault of the flight itself."""
    exit_code = 5


class CameraError(GroundstationError):
    """The camera does not open, or stops delivering frames (or freezes)."""
    exit_code = 6


class PerceptionError(GroundstationError):
    """The obstacle model failed: an exception, NaN or out-of-range output, no estimate."""
    exit_code = 7


class BatteryError(FlightError):
    exit_code = 8


class GeofenceError(FlightError):
    """The position estimate left the map's free space."""
    exit_code = 9


class MissionTimeoutError(FlightError):
    exit_code = 10


class NotAtGoalError(FlightError):
    """Landed, but not at the place."""
    exit_code = 11


class InterruptedFlight(GroundstationError):
    """Ctrl-C (SIGINT) or SIGTERM: the drone landed, or was stopped on a second Ctrl-C."""
    exit_code = 130

    def __init__(self, message: str, exit_code: int = 130):
        super().__init__(message)
        self.exit_code = exit_code
