"""The setpoint streaming thread: hover setpoints at a steady rate, whatever the pipeline does.

The Crazyflie's commander watchdog levels the vehicle after 500 ms without setpoints and cuts
the motors after 2 s (firmware COMMANDER_WDT_TIMEOUT_STABILIZE / _SHUTDOWN), so setpoints must
keep flowing while a slow depth estimate runs. The thread asks ``provider(now_s)`` for the
command at every tick and sends it; the vehicle decides what to fly by changing what the
provider returns.
"""

from __future__ import annotations

import threading
import time
from typing import Callable, Optional

from ..ticker import Ticker
from .hover_command import HoverCommand


def cflib_yawrate_sign() -> int:
    """+1 when cflib's ``send_hover_setpoint`` takes counter-clockwise-positive yaw rates.

    cflib's commander module gained ``TYPE_HOVER_LEGACY`` together with the sign fix (see
    hover_command.py); without it, positive means clockwise.
    """
    import cflib.crazyflie.commander as commander

    return 1 if hasattr(commander, "TYPE_HOVER_LEGACY") else -1


class SetpointStreamer:
    """Sends ``provider(now)`` through ``commander.send_hover_setpoint`` at ``rate_hz``.

    ``stop_motors()`` ends the stream and sends cflib's stop setpoint (motors off) from any
    thread; nothing is sent after it.
    """

    def __init__(self, commander, rate_hz: float, provider: Callable[[float], Optional[HoverCommand]],
                 clock: Callable[[], float] = time.monotonic):
        self._commander = commander
        self._period_s = 1.0 / float(rate_hz)
        self._provider = provider
        self._clock = clock
        self._lock = threading.Lock()
        self._stopped = threading.Event()
        self._motors_stopped = False
        self._thread: Optional[threading.Thread] = None
        self.sent = 0
        self.last_sent: Optional[HoverCommand] = None
        self.error: Optional[BaseException] = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="CrazyflieSetpoints", daemon=True)
        self._thread.start()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def motors_stopped(self) -> bool:
        return self._motors_stopped

    def _run(self) -> None:
        ticker = Ticker(self._period_s)
        while not self._stopped.is_set():
            try:
                command = self._provider(self._clock())
                with self._lock:
                    if self._stopped.is_set():
                        break
                    if command is not None:
                        self._commander.send_hover_setpoint(*command.args())
                        self.sent += 1
                        self.last_sent = command
            except Exception as exc:  # keep the reason; the vehicle reports it and lands
                self.error = exc
            ticker.wait(self._stopped)  # after a stall (e.g. a stalled link): no burst to catch up

    def stop(self) -> None:
        """End the stream (no stop setpoint)."""
        with self._lock:
            self._stopped.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def stop_motors(self) -> None:
        """End the stream and cut the motors now."""
        with self._lock:
            self._stopped.set()
            if not self._motors_stopped:
                self._motors_stopped = True
                self._commander.send_stop_setpoint()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
