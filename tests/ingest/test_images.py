"""ImageIndex: frames decoded on demand, raw and compressed, from every container."""

from __future__ import annotations

import struct
from pathlib import Path

import cv2
import numpy as np
import pytest

from cobra_twin.errors import IngestError
from cobra_twin.ingest import open_trial
from cobra_twin.ingest.images import decode_image, header_stamp_ns

from .synthetic import HEIGHT, WIDTH, frame_pixels, synthetic_logs  # noqa: F401


@pytest.mark.parametrize("fmt", ["mcap_raw", "mcap_png", "ros2_sqlite3", "ros2_mcap", "ros1"])
def test_frames_decode_to_the_written_pixels(synthetic_logs: dict[str, Path], fmt: str) -> None:  # noqa: F811
    images = open_trial(synthetic_logs[fmt]).images
    assert images is not None and len(images) == 16
    assert images.t_ns.dtype == np.int64 and np.all(np.diff(images.t_ns) > 0)
    for i in (0, 7, 15, 3):  # out of order: the fetcher must seek, not stream
        left, right = images.left(i), images.right(i)
        assert left.shape == (HEIGHT, WIDTH) and left.dtype == np.uint8
        np.testing.assert_array_equal(left, frame_pixels(i, False))
        np.testing.assert_array_equal(right, frame_pixels(i, True))
    with pytest.raises(IndexError):
        images.left(16)
    images.close()


def _cdr_image(stamp: tuple[int, int], enc: str, h: int, w: int, step: int, data: bytes) -> bytes:
    def s(x: str) -> bytes:
        b = x.encode() + b"\0"
        return struct.pack("<I", len(b)) + b

    body = struct.pack("<iI", *stamp) + s("cam")
    body += b"\0" * ((-len(body)) % 4) + struct.pack("<II", h, w) + s(enc)
    body += b"\0"  # is_bigendian
    body += b"\0" * ((-len(body)) % 4) + struct.pack("<I", step) + struct.pack("<I", len(data)) + data
    return b"\x00\x01\x00\x00" + body


def test_raw_decoder_handles_row_padding_and_alignment() -> None:
    img = np.arange(3 * 5, dtype=np.uint8).reshape(3, 5)
    padded = np.zeros((3, 8), np.uint8)
    padded[:, :5] = img
    raw = _cdr_image((12, 345), "mono8", 3, 5, 8, padded.tobytes())
    assert header_stamp_ns(raw, cdr=True) == 12_000_000_345
    np.testing.assert_array_equal(decode_image(raw, "sensor_msgs/msg/Image", "cdr"), img)
    rgb = np.arange(2 * 2 * 3, dtype=np.uint8).reshape(2, 2, 3)
    raw = _cdr_image((1, 0), "rgb8", 2, 2, 6, rgb.tobytes())
    np.testing.assert_array_equal(decode_image(raw, "sensor_msgs/msg/Image", "cdr"), rgb)
    with pytest.raises(IngestError, match="yuv422"):
        decode_image(_cdr_image((1, 0), "yuv422", 1, 1, 2, b"\0\0"), "sensor_msgs/msg/Image", "cdr")


def test_unpadded_mono8_pixels_are_read_from_the_message_without_a_copy() -> None:
    img = np.arange(4 * 6, dtype=np.uint8).reshape(4, 6)
    raw = _cdr_image((3, 0), "mono8", 4, 6, 6, img.tobytes())
    got = decode_image(raw, "sensor_msgs/msg/Image", "cdr")
    np.testing.assert_array_equal(got, img)
    assert np.shares_memory(got, np.frombuffer(raw, np.uint8))  # a view of the message's bytes


def test_jpeg_and_broken_compressed_images() -> None:
    img = np.full((8, 8), 128, np.uint8)
    ok, jpg = cv2.imencode(".jpg", img)
    assert ok
    out = decode_image(jpg.tobytes(), "sensor_msgs/msg/CompressedImage", "file")
    assert out.shape == (8, 8) and abs(int(out.mean()) - 128) <= 2
    with pytest.raises(IngestError, match="could not be decoded"):
        decode_image(b"not a png", "sensor_msgs/msg/CompressedImage", "file")
