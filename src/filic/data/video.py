"""Camera streams as mp4 through PyAV: H.264 (libx264), yuv420p, one frame per ``1/fps`` tick.

Frame ``i`` of an episode has pts ``i`` in a ``1/fps`` time base; no B-frames, so packets are in display
order and rerun / torchcodec can stream the files directly. Decoding returns exactly the frames whose
timestamps fall in the episode's window and fails loudly otherwise.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
from av.video.stream import VideoStream

from filic.errors import FilicError

FALLBACK_CODECS = ("libx264", "libopenh264", "mpeg4")


@dataclass(frozen=True)
class VideoConfig:
    """Encoder settings (libx264): crf 0 is lossless, 18-23 visually lossless-ish; gop is the keyframe interval.

    The default (``compact``: crf 20, 4:2:0) changes a 96x128 peg-in-hole frame by 2.5 grey levels on average
    and up to 150 at edges; ``lossless`` (crf 0, 4:4:4, about 4x larger) keeps every pixel within 2 levels (the
    RGB <-> YUV rounding). Lossless frames are what the camera delivered, but the policies trained on them
    inserted less often (docs/experiments.md, Data): the default stays compact.
    """

    codec: str = "libx264"
    crf: int = 20
    preset: str = "veryfast"
    gop: int = 10
    pix_fmt: str = "yuv420p"


VIDEO_QUALITIES: dict[str, VideoConfig] = {
    "compact": VideoConfig(),
    "lossless": VideoConfig(crf=0, pix_fmt="yuv444p"),
}


def video_config(quality: str) -> VideoConfig:
    """The encoder settings of a named quality (``lossless`` or ``compact``); FilicError otherwise."""
    if quality not in VIDEO_QUALITIES:
        raise FilicError(f"unknown video quality {quality!r} (choose from {', '.join(VIDEO_QUALITIES)})")
    return VIDEO_QUALITIES[quality]


def quality_of(pix_fmt: str | None) -> str:
    """The named quality a recorded pixel format belongs to (``yuv444p`` lossless, anything else compact)."""
    return "lossless" if pix_fmt == "yuv444p" else "compact"


@dataclass(frozen=True)
class VideoInfo:
    """What the mp4 container says about its first video stream."""

    codec: str
    width: int
    height: int
    pix_fmt: str
    fps: float
    duration_s: float


def available_codec(preferred: str) -> str:
    """The preferred encoder if PyAV's FFmpeg has it, else the first of FALLBACK_CODECS that it has."""
    for name in (preferred, *FALLBACK_CODECS):
        try:
            av.codec.Codec(name, "w")
        except Exception:
            continue
        return name
    raise FilicError(f"no usable video encoder in PyAV (tried {preferred}, {', '.join(FALLBACK_CODECS)})")


class VideoEncoder:
    """Streams uint8 RGB frames ``(H, W, 3)`` into an mp4 file as they arrive."""

    def __init__(self, path: Path, width: int, height: int, fps: int, config: VideoConfig | None = None) -> None:
        if width % 2 or height % 2:
            raise FilicError(f"video frames must have even height and width (yuv420p), got {height}x{width}")
        cfg = config or VideoConfig()
        self.path = path
        self.width, self.height, self.fps = width, height, fps
        self.frames = 0
        self.codec = available_codec(cfg.codec)
        pix_fmt = cfg.pix_fmt if self.codec == "libx264" else "yuv420p"  # the fallback encoders only take 4:2:0
        path.parent.mkdir(parents=True, exist_ok=True)
        self._container = av.open(str(path), mode="w", format="mp4")
        stream = self._container.add_stream(self.codec, rate=fps)
        if not isinstance(stream, VideoStream):
            raise FilicError(f"{self.codec} is not a video encoder")
        stream.width, stream.height, stream.pix_fmt = width, height, pix_fmt
        stream.time_base = Fraction(1, fps)
        stream.codec_context.time_base = Fraction(1, fps)
        if self.codec == "libx264":
            stream.options = {"crf": str(cfg.crf), "preset": cfg.preset, "g": str(cfg.gop), "bf": "0"}
        else:
            stream.codec_context.gop_size = cfg.gop
            stream.codec_context.max_b_frames = 0
            stream.bit_rate = max(200_000, int(0.3 * width * height * fps))
        self._stream = stream
        self._closed = False

    def add(self, image: np.ndarray) -> None:
        """Encode one frame (uint8, ``(height, width, 3)``, RGB)."""
        if image.dtype != np.uint8 or image.shape != (self.height, self.width, 3):
            raise FilicError(
                f"video frame must be uint8 {(self.height, self.width, 3)}, got {image.dtype} {image.shape}"
            )
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24")
        frame.pts = self.frames
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        """Flush the encoder and write the container trailer."""
        if self._closed:
            return
        for packet in self._stream.encode(None):
            self._container.mux(packet)
        self._container.close()
        self._closed = True

    def abort(self) -> None:
        """Close without caring about the file (it is about to be deleted)."""
        if not self._closed:
            self._closed = True
            try:
                self._container.close()
            except Exception:
                pass


def probe(path: Path) -> VideoInfo:
    """Container-level facts of an mp4 (raises FilicError when it cannot be opened)."""
    try:
        with av.open(str(path)) as container:
            if not container.streams.video:
                raise FilicError(f"{path.name}: no video stream")
            s = container.streams.video[0]
            rate = s.average_rate or s.base_rate or 0
            duration = float(s.duration * s.time_base) if s.duration is not None and s.time_base else 0.0
            return VideoInfo(
                codec=s.codec_context.name,
                width=int(s.width),
                height=int(s.height),
                pix_fmt=str(s.codec_context.pix_fmt),
                fps=float(rate),
                duration_s=duration,
            )
    except FilicError:
        raise
    except Exception as exc:
        raise FilicError(f"{path.name}: unreadable video ({_reason(exc)})") from exc


def _reason(exc: Exception) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _in_window(t: float, start_s: float, end_s: float | None, fps: float) -> bool:
    half = 0.5 / fps
    return t >= start_s - half and (end_s is None or t < end_s - half)


def _window(path: Path, fps: float, start_s: float, end_s: float | None) -> Iterator[av.VideoFrame]:
    """Decoded frames whose timestamps fall in ``[start_s, end_s)`` (tolerance half a frame)."""
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        if start_s > 0:
            tb = stream.time_base or Fraction(1, round(fps))
            container.seek(int(start_s / tb), stream=stream, backward=True, any_frame=False)
        n = 0
        for frame in container.decode(stream):
            t = float(frame.time) if frame.time is not None else n / fps
            n += 1
            if end_s is not None and t >= end_s - 0.5 / fps:
                break
            if _in_window(t, start_s, end_s, fps):
                yield frame


def decode(
    path: Path, fps: float, start_s: float = 0.0, end_s: float | None = None, expected: int | None = None
) -> np.ndarray:
    """Frames with timestamps in ``[start_s, end_s)``, uint8 ``(T, H, W, 3)``; FilicError on a bad count."""
    try:
        frames = [frame.to_ndarray(format="rgb24") for frame in _window(path, fps, start_s, end_s)]
    except Exception as exc:
        raise FilicError(f"{path.name}: cannot decode video ({_reason(exc)})") from exc
    if expected is not None and len(frames) != expected:
        raise FilicError(f"{path.name}: decoded {len(frames)} frames, expected {expected}")
    if not frames:
        raise FilicError(f"{path.name}: no frames in [{start_s}, {end_s}) s")
    return np.stack(frames)


def decode_into(out: np.ndarray, path: Path, fps: float, start_s: float, end_s: float) -> None:
    """Decode the window ``[start_s, end_s)`` straight into ``out`` ``(T, H, W, 3)``; exactly T frames."""
    n = 0
    try:
        for frame in _window(path, fps, start_s, end_s):
            if n < out.shape[0]:
                out[n] = frame.to_ndarray(format="rgb24")
            n += 1
    except Exception as exc:
        raise FilicError(f"{path.name}: cannot decode video ({_reason(exc)})") from exc
    if n != out.shape[0]:
        raise FilicError(f"{path.name}: decoded {n} frames, expected {out.shape[0]}")


def count_frames(path: Path, fps: float, start_s: float = 0.0, end_s: float | None = None, full: bool = True) -> int:
    """Frames in the window: decoded (``full``, catches corrupt data) or counted from the packet index."""
    try:
        if full:
            return sum(1 for _ in _window(path, fps, start_s, end_s))
        n = 0
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            tb = stream.time_base or Fraction(1, round(fps))
            for packet in container.demux(stream):
                if packet.pts is not None and packet.size > 0:
                    n += _in_window(float(packet.pts * tb), start_s, end_s, fps)
        return n
    except Exception as exc:
        raise FilicError(f"{path.name}: cannot decode video ({_reason(exc)})") from exc
