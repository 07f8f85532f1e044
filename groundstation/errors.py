"""Errors a user can act on. Each carries the process exit code documented in the README."""


class GroundstationError(Exception):
    """A problem with a one-line explanation that says what to fix."""
    exit_code = 1


class UsageError(GroundstationError):
    exit_code = 2


class ConnectError(GroundstationError):
    exit_code = 3


class PreflightError(GroundstationError):
    exit_code = 4


class FlightError(GroundstationError):
    exit_code = 5


class CameraError(GroundstationError):
    """The camera does not open, or stops delivering frames."""
    exit_code = 6
