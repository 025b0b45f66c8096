"""What the RealSense node does to a frame, as pure functions: no camera, no dora.

Pixel formats the colour sensor can deliver become the Image contract's `rgb8`; Z16 depth
becomes the depth contract's `mono16` array; device timestamps become host UNIX nanoseconds and
device frame numbers become a `seq` that keeps increasing across reconnects.

Every function takes the frame's raw bytes (anything with the buffer protocol: `bytes`, a numpy
array, pyrealsense2's `frame.get_data()`), its size and optionally its row stride, and raises
`FrameError` naming what does not fit, so the node can log it and drop that one frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from gaze2act_nodes import contracts

#: Colour formats the node can request from the camera (env FORMAT).
COLOUR_FORMATS = ("rgb8", "bgr8", "yuyv")

#: Bytes per pixel of each raw format as librealsense lays it out.
BYTES_PER_PIXEL = {"rgb8": 3, "bgr8": 3, "yuyv": 2, "z16": 2}

#: Depth units a RealSense may report, in metres per Z16 unit. D400 cameras default to 1 mm and
#: accept 1 µm .. 1 cm through their "Depth Units" option; L500 cameras use 0.25 mm.
DEPTH_SCALE_RANGE_M = (1e-6, 1e-2)

#: Device timestamps further than this from the host clock are not UNIX time (see `stamp_ns`).
CLOCK_TOLERANCE_NS = 5_000_000_000

#: 298·(Y − 16) + 128 for every Y: the luma term of the BT.601 fixed-point YUYV conversion.
_LUMA_TERM = 298 * (np.arange(256, dtype=np.int32) - 16) + 128


class FrameError(ValueError):
    """A frame that does not fit its declared size or format; the message says how."""


def rows(data, width: int, height: int, fmt: str, stride: int | None = None) -> np.ndarray:
    """The frame's pixel rows as a (height, width × bytes per pixel) uint8 view.

    `stride` is the row pitch in bytes of a flat buffer (librealsense's
    `get_stride_in_bytes()`); rows may be padded beyond the pixels, and the padding is cut off
    here. A strided buffer (pyrealsense2 describes padded rows that way, and numpy slices are
    such) already leaves the padding out, so `stride` does not apply to it.
    """
    if width <= 0 or height <= 0:
        raise FrameError(f"{fmt} frame of size {width}×{height} is empty")
    row_bytes = width * BYTES_PER_PIXEL[fmt]
    flat, strided = _bytes(data, fmt)
    stride = row_bytes if stride is None or strided else int(stride)
    if stride < row_bytes:
        raise FrameError(
            f"{fmt} frame {width}×{height}: row stride {stride} bytes is shorter than "
            f"one row of pixels ({row_bytes} bytes)"
        )
    # The last row may end at its last pixel rather than at a full stride.
    full, trimmed = stride * height, stride * (height - 1) + row_bytes
    if flat.size not in (full, trimmed):
        raise FrameError(
            f"{fmt} frame {width}×{height} (stride {stride}) has {flat.size} bytes, "
            f"expected {full}"
        )
    if flat.size == trimmed and trimmed != full:
        flat = np.concatenate([flat, np.zeros(full - trimmed, np.uint8)])
    return flat.reshape(height, stride)[:, :row_bytes]


def _bytes(data, fmt: str) -> tuple[np.ndarray, bool]:
    """The buffer's bytes, flat, and whether they came from a strided layout."""
    if not isinstance(data, np.ndarray):
        try:
            return np.frombuffer(data, dtype=np.uint8), False
        except BufferError:
            pass  # a strided buffer: numpy reads it through its shape and strides
        except (TypeError, ValueError) as e:
            raise FrameError(f"{fmt} frame data is not a buffer: {e}") from None
        data = np.asarray(data)
    if data.flags.c_contiguous:
        return data.reshape(-1).view(np.uint8), False
    return np.ascontiguousarray(data).reshape(-1).view(np.uint8), True


def rgb_from_rgb8(data, width: int, height: int, stride: int | None = None) -> np.ndarray:
    """RGB8 as delivered (librealsense converts the sensor's YUYV itself): H×W×3 uint8."""
    pixels = rows(data, width, height, "rgb8", stride).reshape(height, width, 3)
    return np.ascontiguousarray(pixels)


def rgb_from_bgr8(data, width: int, height: int, stride: int | None = None) -> np.ndarray:
    """BGR8 with the channels swapped into RGB order: H×W×3 uint8."""
    pixels = rows(data, width, height, "bgr8", stride).reshape(height, width, 3)
    return np.ascontiguousarray(pixels[:, :, ::-1])


def rgb_from_yuyv(data, width: int, height: int, stride: int | None = None) -> np.ndarray:
    """YUYV (YUY2, 4:2:2) to RGB8, BT.601 limited range: H×W×3 uint8.

    The RealSense colour sensors' UVC stream is YUY2 with BT.601 coefficients and limited
    ("studio") range: Y in 16..235, U and V in 16..240 around 128. Bytes come as Y0 U Y1 V:
    two pixels share one chroma pair. The arithmetic is the usual 8-bit fixed-point form of
    BT.601 (C = Y − 16, D = U − 128, E = V − 128; R = (298C + 409E + 128) >> 8, G = (298C −
    100D − 208E + 128) >> 8, B = (298C + 516D + 128) >> 8, clamped), the same formula
    librealsense's scalar YUY2 unpacker uses; its SIMD path (what `rgb8` from the camera gives)
    rounds differently and lands within 2 levels of it on random frames (253 for saturated
    red, not 255).
    """
    if width % 2:
        raise FrameError(f"yuyv frame width {width} is odd: YUYV packs pixels in pairs")
    packed = rows(data, width, height, "yuyv", stride).reshape(height, width // 2, 4)
    # Chroma terms once per pixel pair, broadcast over both lumas (twice as fast as repeating).
    luma = _LUMA_TERM[packed[:, :, 0::2]]  # (H, W/2, 2)
    u = packed[:, :, 1].astype(np.int32) - 128
    v = packed[:, :, 3].astype(np.int32) - 128
    rgb = np.empty((height, width // 2, 2, 3), np.uint8)
    for channel, chroma in enumerate((409 * v, -100 * u - 208 * v, 516 * u)):
        value = luma + chroma[:, :, None]
        value >>= 8
        np.clip(value, 0, 255, out=value)
        rgb[..., channel] = value
    return rgb.reshape(height, width, 3)


_TO_RGB = {"rgb8": rgb_from_rgb8, "bgr8": rgb_from_bgr8, "yuyv": rgb_from_yuyv}


def to_rgb(fmt: str, data, width: int, height: int, stride: int | None = None) -> np.ndarray:
    """Any colour format the node requests (COLOUR_FORMATS) as H×W×3 RGB8."""
    convert = _TO_RGB.get(fmt)
    if convert is None:
        raise FrameError(f"colour format {fmt!r} is not one of {', '.join(COLOUR_FORMATS)}")
    return convert(data, width, height, stride)


def depth_from_z16(data, width: int, height: int, stride: int | None = None) -> np.ndarray:
    """Z16 depth (little-endian uint16 sensor units, 0 = no depth) as an H×W uint16 array."""
    raw = rows(data, width, height, "z16", stride)
    return np.ascontiguousarray(raw).view("<u2").astype(np.uint16, copy=False)


def depth_scale(scale_m: float) -> float:
    """Checks the metres per Z16 unit a device reports; returns it as a float.

    A value outside DEPTH_SCALE_RANGE_M is not a depth unit: the sensor is no depth sensor or
    its "Depth Units" option was set to something nonsensical.
    """
    lo, hi = DEPTH_SCALE_RANGE_M
    value = float(scale_m)
    if not (math.isfinite(value) and lo <= value <= hi):
        raise FrameError(
            f"the device reports a depth scale of {scale_m} m per unit, outside {lo:g}..{hi:g}: "
            "check the depth sensor's Depth Units option (realsense-viewer) or leave DEPTH off"
        )
    return value


def depth_metres(depth: np.ndarray, scale_m: float) -> np.ndarray:
    """Z16 units to metres (float32), NaN where the sensor has no depth (0)."""
    metres = depth.astype(np.float32) * np.float32(depth_scale(scale_m))
    metres[depth == 0] = np.nan
    return metres


def stamp_ns(domain: str, timestamp_ms: float, host_ns: int) -> tuple[int, str]:
    """The frame's capture time on the host UNIX clock, and where it came from.

    librealsense stamps frames in one of three domains (`frame.get_frame_timestamp_domain()`):
    `global_time` (the device clock mapped onto the host clock by librealsense, UNIX ms) and
    `system_time` (host UNIX ms at arrival, when the device has no usable clock) are on the
    host clock and are used as they are; `hardware_clock` counts from device power-up, so the
    host receive time `host_ns` stands in. A global or system stamp more than
    CLOCK_TOLERANCE_NS away from the host clock cannot be this frame's capture time on it (a
    defensive check: consumers pair stamps across nodes) and is replaced the same way. The
    second value says which it was: `device` or `host`.
    """
    if domain in ("global_time", "system_time") and math.isfinite(timestamp_ms):
        # Whole and fractional milliseconds apart: ms × 1e6 in floating point would be off by
        # tens of ns at today's epoch values.
        whole = math.floor(timestamp_ms)
        device_ns = int(whole) * 1_000_000 + round((timestamp_ms - whole) * 1e6)
        if device_ns > 0 and abs(device_ns - host_ns) <= CLOCK_TOLERANCE_NS:
            return device_ns, "device"
    return int(host_ns), "host"


class SeqCounter:
    """Maps device frame numbers onto a `seq` that only grows.

    The first session's `seq` is the device's frame number, so a gap in `seq` means the camera
    dropped frames. A reconnect restarts the device's count; `restart()` makes the next frame
    continue one past the last `seq` sent instead of going back.
    """

    def __init__(self) -> None:
        self._offset = 0
        self._last: int | None = None
        self._restarted = False

    def restart(self) -> None:
        self._restarted = True

    def __call__(self, frame_number: int) -> int:
        frame_number = int(frame_number)
        if self._restarted and self._last is not None:
            self._offset = self._last + 1 - frame_number
        self._restarted = False
        seq = frame_number + self._offset
        if self._last is not None and seq <= self._last:
            # The device counter went back without a reconnect (firmware reset): carry on.
            self._offset += self._last + 1 - seq
            seq = self._last + 1
        self._last = seq
        return seq


@dataclass(frozen=True)
class RawFrame:
    """One frame as the camera delivered it, lifted out of pyrealsense2's types."""

    #: One of COLOUR_FORMATS, or `z16` for depth.
    fmt: str
    #: The pixel bytes (buffer protocol), `stride` bytes per row.
    data: object
    width: int
    height: int
    stride: int
    #: The device's frame counter.
    number: int
    #: librealsense's timestamp domain name and the frame's timestamp in it (ms).
    domain: str
    timestamp_ms: float
    #: Host UNIX time when the frame reached the node.
    host_ns: int

    def stamp(self) -> tuple[int, str]:
        return stamp_ns(self.domain, self.timestamp_ms, self.host_ns)


def colour_message(raw: RawFrame, frame_id: str, seq: int):
    """An Image contract message (rgb8) from a colour frame: (UInt8Array, metadata)."""
    pixels = to_rgb(raw.fmt, raw.data, raw.width, raw.height, raw.stride)
    return contracts.image(pixels, "rgb8", frame_id, raw.stamp()[0], seq)


def depth_message(raw: RawFrame, scale_m: float, frame_id: str, seq: int):
    """A depth contract message (mono16) from a Z16 frame: (UInt16Array, metadata)."""
    if raw.fmt != "z16":
        raise FrameError(f"depth frame in format {raw.fmt!r}, expected z16")
    depth = depth_from_z16(raw.data, raw.width, raw.height, raw.stride)
    return contracts.depth_image(depth, depth_scale(scale_m), frame_id, raw.stamp()[0], seq)
