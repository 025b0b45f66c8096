"""The node's pyrealsense2 side on real librealsense frames, without a camera.

librealsense's software sensor builds genuine `rs.frame`s from bytes we choose, so what
`raw_frame` reads from them (data, stride, frame number, timestamp domain) and the conversions
after it run as they would on a camera's frames; librealsense's own YUYV decoder is the
reference for ours. Also: with no camera attached, librealsense finds none and the node says so.
"""

import time
import unittest

import numpy as np

try:
    import pyrealsense2 as rs
except ImportError as e:  # a missing libusb-1.0-0 shows up here
    raise ImportError(
        f"pyrealsense2 does not load ({e}): scripts/setup.sh installs it and libusb-1.0-0"
    ) from e

import realsense_capture as node_main
import realsense_frames as frames
from realsense_camera import RealSense, device_info, raw_frame, stream_modes
from realsense_settings import Settings
from test_realsense_capture import FakeNode


class SoftwareSensor:
    """A colour + depth sensor of librealsense's software device, fed frame by frame."""

    def __init__(self, width, height):
        self.width, self.height = width, height
        self.device = rs.software_device()
        self.device.register_info(rs.camera_info.name, "Intel RealSense D435 (software)")
        self.device.register_info(rs.camera_info.serial_number, "012345678901")
        self.sensor = self.device.add_sensor("Stereo and colour")
        self.colour = self._stream(rs.stream.color, 1, rs.format.yuyv)
        self.depth = self._stream(rs.stream.depth, 2, rs.format.z16)
        self.queue = rs.frame_queue(4)
        self.sensor.open([self.colour, self.depth])
        self.sensor.start(self.queue)
        self._alive = []  # librealsense reads the pixels after on_video_frame returns

    def _stream(self, kind, uid, fmt):
        stream = rs.video_stream()
        stream.type, stream.index, stream.uid = kind, 0, uid
        stream.width, stream.height, stream.fps, stream.bpp, stream.fmt = (
            self.width, self.height, 30, 2, fmt
        )
        intrinsics = rs.intrinsics()
        intrinsics.width, intrinsics.height = self.width, self.height
        intrinsics.fx = intrinsics.fy = 100.0
        intrinsics.ppx, intrinsics.ppy = self.width / 2, self.height / 2
        stream.intrinsics = intrinsics
        return self.sensor.add_video_stream(stream)

    def frame(self, profile, pixels: np.ndarray, stride, number, domain, timestamp_ms):
        frame = rs.software_video_frame()
        frame.pixels = pixels
        frame.bpp = 2
        frame.stride = stride
        frame.timestamp = timestamp_ms
        frame.domain = domain
        frame.frame_number = number
        frame.profile = profile.as_video_stream_profile()
        self._alive.append((frame, pixels))
        self.sensor.on_video_frame(frame)
        return self.queue.wait_for_frame(2000)

    def close(self):
        self.sensor.stop()
        self.sensor.close()


class RealFrames(unittest.TestCase):
    W, H = 64, 8

    def setUp(self):
        self.camera = SoftwareSensor(self.W, self.H)

    def tearDown(self):
        self.camera.close()

    def test_yuyv_matches_librealsense_own_decoder(self):
        yuyv = np.random.default_rng(7).integers(0, 256, self.W * self.H * 2, dtype=np.uint8)
        frame = self.camera.frame(
            self.camera.colour, yuyv, 2 * self.W, 5, rs.timestamp_domain.hardware_clock, 1.0
        )
        raw = raw_frame(frame, "yuyv", host_ns=123)
        ours = frames.to_rgb(raw.fmt, raw.data, raw.width, raw.height, raw.stride)
        decoded = rs.yuy_decoder().process(frame)
        theirs = np.asarray(decoded.get_data()).reshape(self.H, self.W, 3)
        # Same BT.601 limited-range formula; librealsense's SIMD path rounds differently.
        diff = np.abs(ours.astype(int) - theirs.astype(int))
        self.assertLessEqual(diff.max(), 3, f"mean difference {diff.mean():.2f}")
        self.assertLess(diff.mean(), 1.0)

    def test_padded_rows_frame_number_and_host_stamp(self):
        stride = 2 * self.W + 16
        yuyv = np.zeros((self.H, stride), np.uint8)
        yuyv[:, : 2 * self.W] = np.tile([81, 90, 81, 240], self.W // 2)  # red
        yuyv[:, 2 * self.W:] = 99  # padding the conversion must skip
        frame = self.camera.frame(
            self.camera.colour, yuyv.ravel(), stride, 41, rs.timestamp_domain.hardware_clock, 5.0
        )
        raw = raw_frame(frame, "yuyv", host_ns=1_800_000_000_000_000_000)
        self.assertEqual((raw.width, raw.height, raw.number), (self.W, self.H, 41))
        self.assertEqual(raw.domain, "hardware_clock")
        data, meta = frames.colour_message(raw, "robot/head", 41)
        self.assertEqual(data.to_pylist(), [255, 0, 0] * self.W * self.H)
        self.assertEqual(meta["stamp_ns"], 1_800_000_000_000_000_000)  # device clock: host time

    def test_depth_and_global_time(self):
        now_ms = time.time() * 1000
        depth = np.arange(self.W * self.H, dtype=np.uint16) * 10
        frame = self.camera.frame(
            self.camera.depth, depth, 2 * self.W, 3, rs.timestamp_domain.global_time, now_ms
        )
        raw = raw_frame(frame, "z16", host_ns=time.time_ns())
        self.assertEqual(raw.domain, "global_time")
        data, meta = frames.depth_message(raw, 0.001, "robot/head", 3)
        self.assertEqual(data.to_pylist(), depth.tolist())
        self.assertEqual(meta["stamp_ns"], frames.stamp_ns("global_time", now_ms, raw.host_ns)[0])
        self.assertLess(abs(meta["stamp_ns"] - raw.host_ns), 1_000_000_000)


class Device(unittest.TestCase):
    def setUp(self):
        self.camera = SoftwareSensor(64, 8)

    def tearDown(self):
        self.camera.close()

    def test_info_and_modes(self):
        info = device_info(rs, self.camera.device)
        self.assertEqual(info.name, "Intel RealSense D435 (software)")
        self.assertEqual(info.serial, "012345678901")
        self.assertIsNone(info.usb)  # not a USB device
        wanted = {rs.stream.color: rs.format.yuyv, rs.stream.depth: rs.format.z16}
        self.assertEqual(
            stream_modes(self.camera.device, wanted),
            ["Color 64×8 yuyv @ 30", "Depth 64×8 z16 @ 30"],
        )
        self.assertEqual(stream_modes(self.camera.device, {rs.stream.color: rs.format.rgb8}), [])


class NoCamera(unittest.TestCase):
    def setUp(self):
        self.camera = RealSense(rs, Settings(retry_s=0.1))
        if self.camera.devices():
            self.skipTest("a RealSense is connected here")

    def test_librealsense_finds_none_and_the_node_says_so(self):
        node = FakeNode()
        config = Settings(no_device="exit")
        code = node_main.run(node, RealSense(rs, config), config)
        self.assertEqual(code, node_main.EXIT_NO_DEVICE)
        (error,) = node.messages("error")
        self.assertIn(f"librealsense {rs.__version__} found no camera", error)


if __name__ == "__main__":
    unittest.main()
