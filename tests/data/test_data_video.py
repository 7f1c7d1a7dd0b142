"""mp4 encode/decode through PyAV: exact frame counts, episode windows, codec fallback, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from filic.data.video import (
    VideoConfig,
    VideoEncoder,
    available_codec,
    count_frames,
    decode,
    probe,
    quality_of,
    video_config,
)
from filic.errors import FilicError


def _levels(n: int) -> np.ndarray:
    """Frames of one flat grey level each (10, 15, 20, ...): the level identifies the frame after decoding."""
    return np.stack([np.full((16, 24, 3), 10 + 5 * i, np.uint8) for i in range(n)])


def _encode(path, frames, config=None):
    enc = VideoEncoder(path, frames.shape[2], frames.shape[1], 25, config)
    for f in frames:
        enc.add(f)
    enc.close()
    return enc


@pytest.mark.parametrize("codec", ["libx264", "mpeg4"])
def test_exact_count_and_window(tmp_path, codec):
    frames = _levels(30)
    enc = _encode(tmp_path / "a.mp4", frames, VideoConfig(codec=codec))
    assert enc.codec == codec
    info = probe(tmp_path / "a.mp4")
    assert (info.width, info.height, info.fps) == (24, 16, 25.0)
    assert info.codec == ("h264" if codec == "libx264" else "mpeg4")
    full = decode(tmp_path / "a.mp4", 25, 0.0, 30 / 25, expected=30)
    assert full.shape == (30, 16, 24, 3)
    np.testing.assert_allclose(full.mean(axis=(1, 2, 3)), frames.mean(axis=(1, 2, 3)), atol=2.0)
    window = decode(tmp_path / "a.mp4", 25, 10 / 25, 20 / 25, expected=10)
    np.testing.assert_allclose(window.mean(axis=(1, 2, 3)), 10 + 5 * np.arange(10, 20), atol=2.0)
    assert count_frames(tmp_path / "a.mp4", 25, 10 / 25, 20 / 25) == 10
    assert count_frames(tmp_path / "a.mp4", 25, full=False) == 30
    with pytest.raises(FilicError, match="expected 31"):
        decode(tmp_path / "a.mp4", 25, 0.0, None, expected=31)


def test_codec_fallback_and_errors(tmp_path):
    assert available_codec("no-such-encoder") in ("libx264", "libopenh264", "mpeg4")
    with pytest.raises(FilicError, match="even"):
        VideoEncoder(tmp_path / "b.mp4", 15, 16, 25)
    enc = VideoEncoder(tmp_path / "c.mp4", 16, 16, 25)
    with pytest.raises(FilicError, match="uint8"):
        enc.add(np.zeros((16, 16, 3), np.float32))
    enc.abort()
    (tmp_path / "junk.mp4").write_bytes(b"not a video")
    with pytest.raises(FilicError, match=r"junk\.mp4"):
        probe(tmp_path / "junk.mp4")
    with pytest.raises(FilicError, match=r"junk\.mp4"):
        decode(tmp_path / "junk.mp4", 25)


def test_lossless_quality_returns_the_frames_it_was_given(tmp_path):
    # noise: fine detail everywhere, the hardest case for a codec
    frames = np.random.default_rng(0).integers(0, 256, (12, 32, 48, 3), dtype=np.uint8)
    errors = {}
    for quality in ("lossless", "compact"):
        _encode(tmp_path / f"{quality}.mp4", frames, video_config(quality))
        decoded = decode(tmp_path / f"{quality}.mp4", 25, expected=len(frames))
        errors[quality] = np.abs(decoded.astype(np.int16) - frames.astype(np.int16))
        assert quality_of(probe(tmp_path / f"{quality}.mp4").pix_fmt) == quality
    assert errors["lossless"].max() <= 2  # the RGB <-> YUV rounding only
    assert errors["compact"].mean() > 10 * errors["lossless"].mean()
    assert VideoConfig() == video_config("compact")  # the recorder's default


def test_unknown_video_quality_is_a_clear_error():
    with pytest.raises(FilicError, match="unknown video quality 'best'"):
        video_config("best")
