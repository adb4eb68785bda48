"""Check a camera source for the MAVLink vehicle and measure its latency (docs/mavlink.md, "Camera").

    python -m mononav_vehicles.mavlink.camera_check SOURCE [--seconds 10] [--out DIR] [--every-s 0.5]

SOURCE is what ``vehicle.camera_source`` takes (a device index, a video file, an RTSP/HTTP URL,
a GStreamer pipeline ending in ``appsink``). It is read exactly as the vehicle reads it
(:class:`~mononav_vehicles.mavlink.camera.CaptureSource`: newest frame only, stamped on arrival
with the host's monotonic clock); the command prints the frame size and rate and the largest
gap between frames, and saves the newest frame every ``--every-s`` as ``DIR/arrival-<ms>.png``,
<ms> being its arrival on that clock.

Latency: while it runs in a terminal it also shows that clock there (``clock <ms> ms``). Point
the camera at the terminal, then read the clock in each saved image: ``camera_latency_s`` is
the median of (arrival - shown) / 1000. The screen's own refresh and the terminal's drawing add
up to about a display frame (~17 ms at 60 Hz), so the figure errs long (frames are posed a
little early), never short by more than that.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path
from typing import Optional

from .errors import MavlinkError


def _clock_ms() -> int:
    return int(time.monotonic() * 1000)


def _show_clock(stop: threading.Event, stream) -> None:
    while not stop.is_set():
        stream.write(f"\rclock {_clock_ms():>12d} ms   ")
        stream.flush()
        stop.wait(0.01)
    stream.write("\n")


def check(source, seconds: float, out: Optional[Path], every_s: float, width=None, height=None,
          show_clock: bool = False, report=print) -> dict:
    """Read ``source`` for ``seconds``; returns the figures (and saves frames under ``out``)."""
    import cv2

    from .camera import CaptureSource

    capture = CaptureSource(source, lambda: time.monotonic(), width, height)
    capture.start()
    stop = threading.Event()
    clock = threading.Thread(target=_show_clock, args=(stop, sys.stdout), daemon=True) if show_clock else None
    arrivals, saved, size = [], [], None
    try:
        first = capture.wait_first(5.0)
        size = (first.image.shape[1], first.image.shape[0])
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
        if clock is not None:
            clock.start()
        last_index, next_save = -1, time.monotonic()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            frame = capture.latest()
            if frame is not None and frame.index != last_index:
                last_index = frame.index
                arrivals.append(frame.time_s)
                if out is not None and time.monotonic() >= next_save:
                    path = out / f"arrival-{int(frame.time_s * 1000)}.png"
                    cv2.imwrite(str(path), cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR))
                    saved.append(path)
                    next_save += every_s
            elif capture.ended:
                break
            time.sleep(0.002)
    finally:
        stop.set()
        if clock is not None:
            clock.join(timeout=1.0)
        capture.close()
    gaps = [b - a for a, b in zip(arrivals, arrivals[1:])]
    span = arrivals[-1] - arrivals[0] if len(arrivals) > 1 else 0.0
    figures = {"width": size[0], "height": size[1], "frames": len(arrivals),
               "rate_hz": (len(arrivals) - 1) / span if span > 0 else None,
               "largest_gap_ms": round(max(gaps) * 1000, 1) if gaps else None, "saved": [str(p) for p in saved]}
    rate = f"{figures['rate_hz']:.1f} Hz" if figures["rate_hz"] else "rate unknown"
    report(f"{source}: {size[0]}x{size[1]}, {len(arrivals)} frames, {rate}, largest gap "
           f"{figures['largest_gap_ms']} ms" + (" (the file ended)" if capture.ended else ""))
    if saved:
        report(f"saved {len(saved)} frames in {out} as arrival-<ms>.png (host monotonic clock); "
               "camera_latency_s = median(arrival - clock shown in the image) / 1000")
    return figures


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mononav_vehicles.mavlink.camera_check",
                                     description="Check a vehicle.camera_source and measure its latency.")
    parser.add_argument("source", help="device index, video file, RTSP/HTTP URL or GStreamer pipeline")
    parser.add_argument("--seconds", type=float, default=10.0, help="how long to read (default 10)")
    parser.add_argument("--out", type=Path, default=None, help="save frames here as arrival-<ms>.png")
    parser.add_argument("--every-s", type=float, default=0.5, help="save the newest frame this often (default 0.5)")
    parser.add_argument("--width", type=int, default=None, help="ask a device for this width")
    parser.add_argument("--height", type=int, default=None, help="ask a device for this height")
    parser.add_argument("--no-clock", action="store_true", help="do not show the clock in the terminal")
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.every_s <= 0:
        parser.exit(2, "camera_check: --seconds and --every-s must be > 0\n")
    source = args.source.strip()
    source = int(source) if source.lstrip("-").isdigit() else source
    try:
        check(source, args.seconds, args.out, args.every_s, args.width, args.height,
              show_clock=not args.no_clock and sys.stdout.isatty())
    except MavlinkError as exc:
        parser.exit(2, f"camera_check: {exc}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
