"""Arrow payloads and dora metadata for the contracts the Python nodes send (DESIGN.md §2).

The Rust side (gaze2act_messages) decodes these and rejects anything that differs, so the field
names and types here are the contract: integers for counters and stamps, strings for names.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

#: Raw encodings and their channel counts, as `gaze2act_messages::ImageEncoding` spells them.
CHANNELS = {"rgb8": 3, "bgr8": 3, "mono8": 1}


class ContractError(ValueError):
    """A value that the contract does not allow; the message names the field."""


def image(pixels: np.ndarray, encoding: str, frame_id: str, stamp_ns: int, seq: int):
    """An Image message: row-major HWC uint8 pixels → (UInt8Array, metadata)."""
    if encoding not in CHANNELS:
        raise ContractError(f"image encoding {encoding!r} is not one of {sorted(CHANNELS)}")
    if pixels.dtype != np.uint8:
        raise ContractError(f"image pixels must be uint8, got {pixels.dtype}")
    channels = CHANNELS[encoding]
    if pixels.ndim == 2 and channels == 1:
        pixels = pixels[:, :, None]
    if pixels.ndim != 3 or pixels.shape[2] != channels:
        raise ContractError(
            f"image pixels of shape {pixels.shape} do not fit encoding {encoding} "
            f"(H×W×{channels} expected)"
        )
    height, width = pixels.shape[:2]
    if width == 0 or height == 0:
        raise ContractError(f"image of size {width}×{height} is empty")
    data = _arrow(pixels, pa.uint8())
    return data, {
        "encoding": encoding,
        "width": int(width),
        "height": int(height),
        "frame_id": frame_id,
        "stamp_ns": _stamp(stamp_ns),
        "seq": int(seq),
    }


def depth_image(depth: np.ndarray, depth_scale_m: float, frame_id: str, stamp_ns: int, seq: int):
    """A depth frame: row-major H×W uint16 sensor units → (UInt16Array, metadata).

    `encoding` is `mono16` and `depth_scale_m` converts units to metres (RealSense: 0.001);
    0 means no depth at that pixel.
    """
    if depth.dtype != np.uint16 or depth.ndim != 2:
        raise ContractError(f"depth must be H×W uint16, got {depth.dtype} of shape {depth.shape}")
    if not (np.isfinite(depth_scale_m) and depth_scale_m > 0):
        raise ContractError(f"depth_scale_m must be a positive number, got {depth_scale_m}")
    height, width = depth.shape
    if width == 0 or height == 0:
        raise ContractError(f"depth of size {width}×{height} is empty")
    data = _arrow(depth, pa.uint16())
    return data, {
        "encoding": "mono16",
        "width": int(width),
        "height": int(height),
        "depth_scale_m": float(depth_scale_m),
        "frame_id": frame_id,
        "stamp_ns": _stamp(stamp_ns),
        "seq": int(seq),
    }


def _arrow(values: np.ndarray, arrow_type: pa.DataType) -> pa.Array:
    """A flat Arrow array over a C-ordered copy of `values` (the caller may reuse its buffer).

    Built from the buffer rather than with `pa.array`: that one imports pandas on its first
    call when pandas is installed (the Aria SDK brings it), which stalls a node for seconds.
    """
    flat = np.array(values, dtype=values.dtype, order="C", copy=True).reshape(-1)
    return pa.Array.from_buffers(arrow_type, flat.size, [None, pa.py_buffer(flat)])


def _stamp(stamp_ns: int) -> int:
    stamp = int(stamp_ns)
    if stamp < 0:
        raise ContractError(f"stamp_ns {stamp} is negative")
    return stamp
