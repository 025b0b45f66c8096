"""The node's one contact with pyrealsense2: find the camera, stream from it, stop.

Everything librealsense hands out is turned into plain values here (DeviceInfo, RawFrame), so
the capture loop and the tests deal with no pyrealsense2 types.
"""

from __future__ import annotations

import time
from typing import NamedTuple

from realsense_frames import RawFrame
from realsense_settings import Settings


class DeviceInfo(NamedTuple):
    name: str
    serial: str
    #: USB version the camera is connected at ("3.2", "2.1"), when the camera reports it.
    usb: str | None

    def __str__(self) -> str:
        usb = f", USB {self.usb}" if self.usb else ""
        return f"{self.name} (serial {self.serial}{usb})"


class UnsupportedMode(RuntimeError):
    """The camera is there but cannot stream what the settings ask for: a configuration error,
    not something that waiting fixes."""


def device_info(rs, device) -> DeviceInfo:
    """Name, serial and USB version of a pyrealsense2 device."""
    usb = None
    if device.supports(rs.camera_info.usb_type_descriptor):
        usb = device.get_info(rs.camera_info.usb_type_descriptor)
    return DeviceInfo(
        name=device.get_info(rs.camera_info.name),
        serial=device.get_info(rs.camera_info.serial_number),
        usb=usb,
    )


def stream_modes(device, wanted: dict) -> list[str]:
    """The device's video modes of the wanted {stream: format}, e.g. `Color 640×480 rgb8 @ 30`."""
    modes = set()
    for sensor in device.query_sensors():
        for profile in sensor.get_stream_profiles():
            if wanted.get(profile.stream_type()) != profile.format():
                continue
            video = profile.as_video_stream_profile()
            modes.add(
                (profile.stream_name(), video.width(), video.height(),
                 profile.format().name, profile.fps())
            )
    return [f"{s} {w}×{h} {f} @ {fps}" for s, w, h, f, fps in sorted(modes)]


def raw_frame(frame, fmt: str, host_ns: int) -> RawFrame:
    """A pyrealsense2 video frame as a RawFrame (the data stays librealsense's buffer)."""
    video = frame.as_video_frame()
    return RawFrame(
        fmt=fmt,
        data=video.get_data(),
        width=video.get_width(),
        height=video.get_height(),
        stride=video.get_stride_in_bytes(),
        number=video.get_frame_number(),
        domain=video.get_frame_timestamp_domain().name,
        timestamp_ms=video.get_timestamp(),
        host_ns=host_ns,
    )


class RealSense:
    """One camera, streamed through a librealsense pipeline; `start` again after `stop`."""

    def __init__(self, rs, config: Settings):
        self.rs = rs
        self.config = config
        #: librealsense's version, for messages.
        self.library = getattr(rs, "__version__", "")
        # One context for the node's life: librealsense tracks plugging and unplugging in it,
        # so each query_devices() sees what is connected now.
        self.context = rs.context()
        self.pipeline = None
        self.align = None
        #: Metres per depth unit of the streaming camera (None without depth).
        self.depth_scale: float | None = None

    def devices(self) -> list[DeviceInfo]:
        return [device_info(self.rs, d) for d in self.context.query_devices()]

    def start(self, device: DeviceInfo) -> None:
        rs, c = self.rs, self.config
        request = rs.config()
        request.enable_device(device.serial)
        request.enable_stream(rs.stream.color, c.width, c.height, getattr(rs.format, c.fmt), c.fps)
        if c.depth:
            request.enable_stream(
                rs.stream.depth, c.depth_width, c.depth_height, rs.format.z16, c.fps
            )
        pipeline = rs.pipeline(self.context)
        if not request.can_resolve(rs.pipeline_wrapper(pipeline)):
            modes = "; ".join(self.modes(device.serial)) or "none"
            raise UnsupportedMode(
                f"{device} cannot stream {c.describe()}. Its modes in these formats: {modes} "
                "(`rs-enumerate-devices` lists all). Set WIDTH, HEIGHT, FPS, FORMAT "
                "(DEPTH_WIDTH, DEPTH_HEIGHT) to one of them."
            )
        profile = pipeline.start(request)
        self.pipeline = pipeline
        self.depth_scale = None
        self.align = None
        if c.depth:
            self.depth_scale = profile.get_device().first_depth_sensor().get_depth_scale()
            if c.align_depth:
                self.align = rs.align(rs.stream.color)

    def modes(self, serial: str) -> list[str]:
        """The device's colour modes in the requested format, and its Z16 depth modes."""
        rs, c = self.rs, self.config
        wanted = {rs.stream.color: getattr(rs.format, c.fmt)}
        if c.depth:
            wanted[rs.stream.depth] = rs.format.z16
        for device in self.context.query_devices():
            if device.get_info(rs.camera_info.serial_number) == serial:
                return stream_modes(device, wanted)
        return []

    def read(self, timeout_ms: int) -> tuple[RawFrame | None, RawFrame | None] | None:
        """The next (colour, depth) pair, either may be None; None if nothing came in time.

        Raises RuntimeError when the device is gone.
        """
        ok, frames = self.pipeline.try_wait_for_frames(timeout_ms)
        if not ok:
            return None
        host_ns = time.time_ns()
        if self.align is not None:
            frames = self.align.process(frames)
        colour = frames.get_color_frame()
        depth = frames.get_depth_frame() if self.config.depth else None
        return (
            raw_frame(colour, self.config.fmt, host_ns) if colour else None,
            raw_frame(depth, "z16", host_ns) if depth else None,
        )

    def stop(self) -> None:
        pipeline, self.pipeline = self.pipeline, None
        if pipeline is not None:
            try:
                pipeline.stop()
            except RuntimeError:
                # Stopping a pipeline whose device vanished can fail; it is gone either way.
                pass
