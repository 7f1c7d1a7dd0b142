"""The cameras of a real arm, read with PyAV (FFmpeg): a V4L2 device, or a video file for a dry run.

Each camera decodes in a thread of its own and keeps only its newest frame (RGB uint8, (H, W, 3)) with the
monotonic time it arrived, so that a 25 Hz policy tick reads the present and never a queue of old frames. A frame
older than ``max_age_s`` is stale: ``CameraSet.frames`` raises ``StaleFrame`` and the caller holds the arm
(a camera unplugged, a driver stuck). The policy resizes frames to its input size, so the capture size only needs
the training's aspect ratio.

Sources (``--camera NAME=SOURCE``; NAME is the policy's camera, ``eye_arm`` or ``eye_side``):
- ``/dev/videoN``: a V4L2 device, opened with ``size`` (W x H) and ``fps`` when given, MJPEG where the device
  offers it (USB 2 cannot carry two raw 640x480 streams at 30 Hz);
- anything else: a file or URL FFmpeg opens, played at its own frame rate and looped at its end (a recorded
  session replayed through the live path).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from filic.errors import FilicError

FIRST_FRAME_TIMEOUT_S = 5.0


class StaleFrame(FilicError):
    """A camera's newest frame is older than allowed (or none has come)."""


def add_camera_arguments(parser: Any, camera_help: str, stale_help: str) -> None:
    """``--camera``, ``--camera-size``, ``--camera-fps`` and ``--max-frame-age-ms`` (``hardware run`` and
    ``hardware collect``); ``camera_help`` and ``stale_help`` say what the command does with a camera and with a
    stale frame."""
    parser.add_argument("--camera", action="append", default=[], metavar="NAME=SOURCE", help=camera_help)
    parser.add_argument("--camera-size", default="640x480",
                        help="the V4L2 capture size WxH (default 640x480; frames are resized to the input size)")
    parser.add_argument("--camera-fps", type=float, default=30.0, help="the V4L2 frame rate (default 30)")
    parser.add_argument("--max-frame-age-ms", type=float, default=200.0,
                        help=f"a frame older than this is stale: {stale_help} (ms, default 200)")


def parse_camera(spec: str) -> tuple[str, str]:
    """``NAME=SOURCE`` -> (name, source), FilicError when malformed."""
    name, sep, source = spec.partition("=")
    if not sep or not name.strip() or not source.strip():
        raise FilicError(f"a camera is NAME=SOURCE (e.g. eye_arm=/dev/video0), got {spec!r}")
    return name.strip(), source.strip()


class Camera:
    """One source decoded in a daemon thread; ``latest()`` is its newest frame and that frame's age."""

    def __init__(self, name: str, source: str, size: tuple[int, int] | None = None, fps: float | None = None) -> None:
        import av

        self.name, self.source = name, source
        self.device = source.startswith("/dev/video")
        options: dict[str, str] = {}
        if self.device:
            if size is not None:
                options["video_size"] = f"{size[0]}x{size[1]}"
            if fps is not None:
                options["framerate"] = f"{fps:g}"
            options["input_format"] = "mjpeg"
        elif not Path(source).exists() and "://" not in source:
            raise FilicError(f"camera {name}: no such device or file {source!r}")
        try:
            try:
                self._container: Any = av.open(source, format="v4l2" if self.device else None, options=options)
            except av.error.FFmpegError:
                if not self.device:
                    raise
                options.pop("input_format")  # a device without MJPEG: its raw format
                self._container = av.open(source, format="v4l2", options=options)
            self._stream = self._container.streams.video[0]
        except (av.error.FFmpegError, IndexError, OSError) as exc:
            raise FilicError(f"camera {name}: cannot open {source!r} ({exc})") from exc
        self._lock = threading.Lock()
        self._frame: np.ndarray | None = None
        self._t_frame = 0.0
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"filic-camera-{name}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                t0 = time.monotonic()
                for frame in self._container.decode(self._stream):
                    if self._stop.is_set():
                        return
                    if not self.device and frame.time is not None:  # a file plays at its own rate
                        wait = t0 + float(frame.time) - time.monotonic()
                        if wait > 0:
                            time.sleep(wait)
                    image = frame.to_ndarray(format="rgb24")
                    with self._lock:
                        self._frame, self._t_frame = image, time.monotonic()
                if self.device:
                    raise FilicError("the device stopped sending frames")
                self._container.seek(0)  # a file: loop it
        except Exception as exc:  # the reader's failure shows as stale frames and its message
            self.error = exc

    def latest(self) -> tuple[np.ndarray | None, float]:
        """The newest frame (None before the first) and its age (s)."""
        with self._lock:
            return self._frame, (time.monotonic() - self._t_frame if self._frame is not None else float("inf"))

    def wait_first(self, timeout_s: float = FIRST_FRAME_TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout_s
        while self.latest()[0] is None:
            if self.error is not None or time.monotonic() > deadline:
                why = f": {self.error}" if self.error is not None else f" within {timeout_s:g} s"
                raise FilicError(f"camera {self.name} ({self.source}) gave no frame{why}")
            time.sleep(0.01)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        try:
            self._container.close()
        except Exception:  # closing a device that vanished: nothing left to release
            pass


class CameraSet:
    """The named cameras a policy reads; ``frames()`` is one tick's images keyed as the dataset's."""

    def __init__(self, specs: list[str], size: tuple[int, int] | None = None, fps: float | None = None,
                 max_age_s: float = 0.2) -> None:
        if not max_age_s > 0:
            raise FilicError(f"the largest frame age must be positive, got {max_age_s:g} s")
        parsed = [parse_camera(s) for s in specs]
        names = [n for n, _ in parsed]
        if len(set(names)) != len(names):
            raise FilicError(f"a camera is named twice in {names}")
        self.max_age_s = max_age_s
        self.cameras: list[Camera] = []
        try:
            for name, source in parsed:
                self.cameras.append(Camera(name, source, size, fps))
            for camera in self.cameras:
                camera.wait_first()
        except BaseException:
            self.close()
            raise

    def frames(self) -> dict[str, np.ndarray]:
        """``{"observation.images.NAME": frame}`` for every camera; StaleFrame if any frame is too old."""
        out = {}
        for camera in self.cameras:
            frame, age = camera.latest()
            if frame is None or age > self.max_age_s:
                why = f" ({camera.error})" if camera.error is not None else ""
                raise StaleFrame(f"camera {camera.name}'s newest frame is {age * 1e3:.0f} ms old "
                                 f"(limit {self.max_age_s * 1e3:.0f} ms){why}")
            out[f"observation.images.{camera.name}"] = frame
        return out

    def close(self) -> None:
        for camera in self.cameras:
            camera.close()

    def __enter__(self) -> CameraSet:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
