"""What the Aria node reads, as plain values: calibration documents, RGB frames and raw eye gaze
from VRS files, MPS CSVs or a live device. No dora here, so it is testable on recordings alone.

Geometry (gaze → pixel, the upright turn) is not done here but in Rust (crates/aria,
nodes/aria-view): this module only reports what the device measured, on the device clock.
"""

from __future__ import annotations

import datetime
import heapq
import json
from dataclasses import dataclass
from typing import Iterator

import numpy as np
import pyarrow as pa

RGB_LABEL = "camera-rgb"
RGB_FRAME_ID = "aria/camera-rgb"
FISHEYE624 = "CameraModelType.FISHEYE624"


class AriaDataError(RuntimeError):
    """A recording or device that cannot give what the node needs; the text says what to do."""


@dataclass
class Frame:
    pixels: np.ndarray  # H×W×3 uint8, RGB, sensor orientation
    stamp_ns: int  # device clock
    seq: int  # the camera's frame number


@dataclass
class RawGaze:
    yaw_rad: float
    pitch_rad: float
    depth_m: float | None  # None = unknown (MPS general gaze)
    stamp_ns: int  # device clock
    source: str  # mps | device | host-model
    origin_cpf: tuple[float, float, float] = (0.0, 0.0, 0.0)
    confidence: float | None = None


class Recording:
    """An opened VRS file: its calibration now, its samples streamed on demand (a minute of Aria
    RGB is gigabytes, so frames are decoded one at a time)."""

    def __init__(self, path: str, provider, calibration: dict, device: str, gaze: list):
        self.path = path
        self.calibration = calibration
        self.device = device
        self.gaze = gaze
        self.skipped_gaze = 0
        self._provider = provider
        self._rgb = provider.get_stream_id_from_label(RGB_LABEL)

    @property
    def num_frames(self) -> int:
        return self._provider.get_num_data(self._rgb)

    def frames(self) -> Iterator[Frame]:
        for i in range(self.num_frames):
            image, record = self._provider.get_image_data_by_index(self._rgb, i)
            pixels = image.to_numpy_array()
            if pixels.ndim != 3 or pixels.shape[2] != 3 or pixels.dtype != np.uint8:
                raise AriaDataError(
                    f"{self.path}: RGB frame {i} has shape {pixels.shape} {pixels.dtype}, "
                    "expected H×W×3 uint8"
                )
            yield Frame(pixels, int(record.capture_timestamp_ns), int(record.frame_number))

    def samples(self) -> Iterator:
        """Frames and gaze merged in device-time order."""
        return heapq.merge(self.frames(), self.gaze, key=lambda s: s.stamp_ns)


def calibration_doc(device_calibration, device: str) -> dict:
    """The RGB calibration in the JSON schema of crates/aria (the golden file's keys)."""
    cam = device_calibration.get_camera_calib(RGB_LABEL)
    if cam is None:
        raise AriaDataError(f"the device calibration has no {RGB_LABEL} camera")
    model = str(cam.get_model_name())
    if model != FISHEYE624:
        raise AriaDataError(f"{RGB_LABEL} uses {model}; only {FISHEYE624} is supported")
    width, height = (int(v) for v in cam.get_image_size())
    radius = cam.get_valid_radius()
    doc = {
        "rgb_model": FISHEYE624,
        "image_size": [width, height],
        "rgb_params_f_cx_cy_k0-5_p0p1_s0-3": [float(v) for v in cam.get_projection_params()],
        "T_device_rgb": cam.get_transform_device_camera().to_matrix().tolist(),
        "T_device_cpf": device_calibration.get_transform_device_cpf().to_matrix().tolist(),
        "device": device,
    }
    if radius is not None and radius > 0:
        doc["valid_radius"] = float(radius)
    return doc


def _timedelta_ns(t: datetime.timedelta) -> int:
    # Integer arithmetic: float seconds would lose the last digits of device-clock stamps.
    return (t.days * 86_400 + t.seconds) * 1_000_000_000 + t.microseconds * 1000


def gaze_from_eyegaze(g, source: str) -> RawGaze | None:
    """A projectaria_tools EyeGaze (MPS CSV row or on-device sample); None if flagged invalid."""
    depth = float(g.depth)
    origin = (0.0, 0.0, 0.0)
    if source == "device":
        # Gen2: the ray starts at the combined gaze origin, not at the CPF origin.
        if not g.combined_gaze_valid:
            return None
        origin = tuple(float(v) for v in g.combined_gaze_origin_in_cpf)
    yaw, pitch = float(g.yaw), float(g.pitch)
    if not (np.isfinite(yaw) and np.isfinite(pitch)):
        return None
    return RawGaze(
        yaw_rad=yaw,
        pitch_rad=pitch,
        depth_m=depth if np.isfinite(depth) and depth > 0 else None,
        stamp_ns=_timedelta_ns(g.tracking_timestamp),
        source=source,
        origin_cpf=origin,
    )


def read_vrs(path: str, gaze_csv: str | None = None) -> Recording:
    """RGB frames and eye gaze of a VRS file, merged in device-time order.

    Gaze comes from `gaze_csv` (MPS eye gaze, the Gen1 way) when given, else from the file's
    own `eyegaze` stream (Gen2 computes gaze on the device). A Gen1 file without a CSV is an
    error: its eye-tracking camera images need a gaze model first.
    """
    from projectaria_tools.core import data_provider, mps

    provider = data_provider.create_vrs_data_provider(path)
    if provider is None:
        raise AriaDataError(f"{path}: not a readable Aria VRS file")
    device = str(provider.get_device_version()).rsplit(".", 1)[-1].lower()
    calib = provider.get_device_calibration()
    if calib is None:
        raise AriaDataError(f"{path}: the file carries no device calibration")
    if provider.get_stream_id_from_label(RGB_LABEL) is None:
        raise AriaDataError(f"{path}: no {RGB_LABEL} stream")

    if gaze_csv:
        rows = mps.read_eyegaze(gaze_csv)
        if len(rows) == 0:
            raise AriaDataError(f"{gaze_csv}: no eye gaze rows (is it an MPS eye_gaze CSV?)")
        raw = [gaze_from_eyegaze(g, "mps") for g in rows]
    else:
        stream = provider.get_stream_id_from_label("eyegaze")
        if stream is None:
            raise AriaDataError(
                f"{path}: no on-device eyegaze stream ({device} recording); give the MPS eye "
                "gaze CSV of this recording (env GAZE_CSV)"
            )
        raw = [
            gaze_from_eyegaze(provider.get_eye_gaze_data_by_index(stream, i), "device")
            for i in range(provider.get_num_data(stream))
        ]
    gaze = sorted((g for g in raw if g is not None), key=lambda g: g.stamp_ns)
    recording = Recording(path, provider, calibration_doc(calib, device), device, gaze)
    recording.skipped_gaze = len(raw) - len(gaze)
    return recording


def raw_gaze_message(g: RawGaze):
    """The `raw_gaze` topic (gaze2act_aria::EyeGaze): Float64 [yaw, pitch, depth or 0]."""
    data = pa.array([g.yaw_rad, g.pitch_rad, g.depth_m or 0.0], type=pa.float64())
    metadata = {"stamp_ns": int(g.stamp_ns), "source": g.source}
    if any(g.origin_cpf):
        metadata["origin_cpf"] = [float(v) for v in g.origin_cpf]
    if g.confidence is not None:
        metadata["confidence"] = float(g.confidence)
    return data, metadata


def calibration_message(doc: dict):
    """The `calibration` topic (gaze2act_aria::AriaCalibration): Utf8 [json]."""
    return pa.array([json.dumps(doc)]), {"kind": "aria_rgb_calibration"}
