"""The one error type of the MAVLink vehicle: a user-facing, one-line message."""

from mononav_core.errors import MonoNavError


class MavlinkError(MonoNavError):
    """Connecting, the autopilot's answers, its estimate or the camera failed; the message says how to fix it."""
