"""The one error type of the Crazyflie vehicle: a user-facing, one-line message."""

from mononav_core.errors import MonoNavError


class CrazyflieError(MonoNavError):
    """Connecting, the estimator, the camera or the keyboard failed; the message says how to fix it."""
