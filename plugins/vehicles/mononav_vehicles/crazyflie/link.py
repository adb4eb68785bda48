"""The radio link through cflib: connect, reset the Kalman estimator, stream the state.

State comes from two asynchronous log blocks started once (the original opened a synchronous
logger for every frame): the state estimate (position, roll, pitch, yaw) every
``state_period_ms`` and the health block (battery voltage, Kalman position variances) every
``health_period_ms``. Records are stamped with the host's clock on arrival.

Connection sequence (cflib): the link driver for the URI, then the log TOC, memories, param TOC
and all param values ("fully connected"); only then can parameters be written.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from pathlib import Path
from typing import Callable, Optional

from .errors import CrazyflieError
from .state_history import StateHistory, StateSample

STATE_VARIABLES = (
    "stateEstimate.x",
    "stateEstimate.y",
    "stateEstimate.z",
    "stateEstimate.roll",
    "stateEstimate.pitch",
    "stateEstimate.yaw",
)
HEALTH_VARIABLES = ("pm.vbat", "kalman.varPX", "kalman.varPY", "kalman.varPZ")


_log = logging.getLogger(__name__)

def ensure_drivers() -> None:
    """Load cflib's link drivers once (calling init_drivers twice would list them twice)."""
    import cflib.crtp

    if not cflib.crtp.CLASSES:
        try:
            cflib.crtp.init_drivers()
        except Exception as exc:  # a USB library or permission problem deep in a driver
            raise CrazyflieError(f"cannot load the Crazyflie link drivers: {_first_line(exc)}") from None


def _first_line(message) -> str:
    text = str(message).strip()
    return text.splitlines()[0] if text else type(message).__name__


class _CflibLogCapture(logging.Handler):
    """Holds cflib's log records while a link is open. cflib logs its connect failures with
    full tracebacks (9-26 lines); with no handler configured Python's last-resort handler would
    print them. With this handler on the ``cflib`` logger they stay off the terminal (a user who
    configured logging still gets them through the root logger) and the last problem's first
    line is kept for our one-line errors."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.last: Optional[str] = None

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.last = _first_line(record.getMessage())
        except Exception:
            self.last = _first_line(record.msg)


class CrazyflieLink:
    """One connection to one Crazyflie; ``close()`` is safe to call twice."""

    def __init__(self, uri: str, clock: Callable[[], float], state_period_ms: int = 20,
                 health_period_ms: int = 100, toc_cache_dir: Optional[Path] = None):
        from cflib.crazyflie import Crazyflie

        self._log_capture = _CflibLogCapture()
        logging.getLogger("cflib").addHandler(self._log_capture)
        try:
            ensure_drivers()
        except BaseException:
            self._release_log()
            raise
        self.uri = uri
        self._clock = clock
        self._state_period_ms = state_period_ms
        self._health_period_ms = health_period_ms
        cache = None
        if toc_cache_dir is not None:
            Path(toc_cache_dir).mkdir(parents=True, exist_ok=True)
            cache = str(toc_cache_dir)
        try:
            self.cf = Crazyflie(rw_cache=cache)
        except Exception as exc:
            self._release_log()
            raise CrazyflieError(f"cannot set up the Crazyflie link to {uri}: {_first_line(exc)}") from None
        self.history = StateHistory()
        self.battery_v: Optional[float] = None
        self.last_health_s: Optional[float] = None
        self._variances: deque = deque(maxlen=1000)
        self._lock = threading.Lock()
        self._connected = threading.Event()
        self._failure: Optional[str] = None
        self.lost_reason: Optional[str] = None
        self.log_error: Optional[str] = None
        self._log_configs: list = []
        self._open = False
        self.cf.fully_connected.add_callback(self._on_fully_connected)
        self.cf.connection_failed.add_callback(self._on_failed)
        self.cf.connection_lost.add_callback(self._on_lost)

    # -- cflib callbacks (on cflib's threads) -------------------------------------------------
    def _on_fully_connected(self, uri: str) -> None:
        self._connected.set()

    def _on_failed(self, uri: str, message: str) -> None:
        self._failure = str(message).strip().splitlines()[0] if message else "connection failed"
        self._connected.set()

    def _on_lost(self, uri: str, message: str) -> None:
        self.lost_reason = f"lost link to {uri}: {str(message).strip().splitlines()[0] if message else 'no reason given'}"

    def _on_state(self, timestamp_ms, data: dict, logconf) -> None:
        v = [float(data[name]) for name in STATE_VARIABLES]
        self.history.add(StateSample(self._clock(), *v))

    def _on_health(self, timestamp_ms, data: dict, logconf) -> None:
        now = self._clock()
        with self._lock:
            self.battery_v = float(data["pm.vbat"])
            self.last_health_s = now
            self._variances.append((now, float(data["kalman.varPX"]), float(data["kalman.varPY"]), float(data["kalman.varPZ"])))

    def _on_log_error(self, logconf, message: str) -> None:
        self.log_error = f"log block {logconf.name!r}: {message}"

    # -- steps ---------------------------------------------------------------------------------
    def connect(self, timeout_s: float) -> None:
        """Open the link and wait until the TOCs and parameters are downloaded."""
        self._connected.clear()
        self._failure = None
        try:
            self.cf.open_link(self.uri)
        except Exception as exc:  # cflib reports most failures by callback; some raise
            self.close()
            raise CrazyflieError(f"cannot connect to the Crazyflie at {self.uri}: {_first_line(exc)}") from None
        if not self._connected.wait(timeout_s):
            self.close()
            raise CrazyflieError(
                f"no answer from the Crazyflie at {self.uri} within {timeout_s:g} s "
                "(is it switched on, the radio dongle plugged in and the URI's channel/address right?)"
            )
        if self._failure is not None:
            failure = self._failure
            self.close()
            raise CrazyflieError(f"cannot connect to the Crazyflie at {self.uri}: {failure}")
        self._open = True

    def start_logging(self) -> None:
        """Create and start the state and health log blocks."""
        from cflib.crazyflie.log import LogConfig

        for name, period, variables, callback in (
            ("mononav_state", self._state_period_ms, STATE_VARIABLES, self._on_state),
            ("mononav_health", self._health_period_ms, HEALTH_VARIABLES, self._on_health),
        ):
            conf = LogConfig(name=name, period_in_ms=period)
            for var in variables:
                conf.add_variable(var, "float")
            try:
                self.cf.log.add_config(conf)
            except (KeyError, AttributeError) as exc:
                raise CrazyflieError(f"cannot log {', '.join(variables)} on {self.uri}: {exc}") from None
            conf.data_received_cb.add_callback(callback)
            conf.error_cb.add_callback(self._on_log_error)
            conf.start()
            self._log_configs.append(conf)

    def reset_estimator(self, settle_timeout_s: float, threshold: float, window: int) -> None:
        """Reset the Kalman filter and wait until its position variances stop changing.

        Settled (as in the original MonoNav / Bitcraze examples): over the last ``window``
        samples of each of varPX, varPY, varPZ, max - min < ``threshold``.
        """
        self.cf.param.set_value("kalman.resetEstimation", "1")
        time.sleep(0.1)
        self.cf.param.set_value("kalman.resetEstimation", "0")
        reset_s = self._clock()
        deadline = time.monotonic() + settle_timeout_s
        spreads = None
        while time.monotonic() < deadline:
            if self.lost_reason:
                raise CrazyflieError(self.lost_reason)
            with self._lock:
                samples = [s for s in self._variances if s[0] > reset_s]
            if len(samples) >= window:
                recent = samples[-window:]
                spreads = [max(s[k] for s in recent) - min(s[k] for s in recent) for k in (1, 2, 3)]
                if max(spreads) < threshold:
                    return
            time.sleep(0.01)
        detail = (
            f"variance spread x/y/z {spreads[0]:.2g}/{spreads[1]:.2g}/{spreads[2]:.2g} over the last {window} samples"
            if spreads is not None
            else "no variance samples received"
        )
        raise CrazyflieError(
            f"the Kalman estimator did not settle within {settle_timeout_s:g} s ({detail}, threshold {threshold:g}); "
            "check the Flow deck, the lighting and the floor texture, or raise vehicle.estimator_settle_timeout_s"
        )

    def wait_for_state(self, timeout_s: float) -> StateSample:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            latest = self.history.latest()
            if latest is not None:
                return latest
            time.sleep(0.005)
        raise CrazyflieError(f"no state estimate from {self.uri} within {timeout_s:g} s of starting the log blocks")

    @property
    def commander(self):
        return self.cf.commander

    @property
    def connected(self) -> bool:
        return self._open and self.lost_reason is None and self.cf.link is not None

    def close(self) -> None:
        for conf in self._log_configs:
            try:
                if self.cf.link is not None:
                    conf.stop()
            except Exception as exc:  # the link is closed just below either way
                _log.debug("stopping log block %s failed: %s", getattr(conf, "name", "?"), _first_line(exc))
        self._log_configs = []
        try:
            self.cf.close_link()
        except Exception as exc:  # a link that never opened, or whose radio is gone: nothing left to close
            _log.debug("closing the link failed: %s", _first_line(exc))
        finally:
            self._open = False
            self._release_log()

    def _release_log(self) -> None:
        logging.getLogger("cflib").removeHandler(self._log_capture)
