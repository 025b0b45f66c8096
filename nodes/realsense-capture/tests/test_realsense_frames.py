"""Pixel formats, depth and stamps of the RealSense node, without a camera or dora.

The YUYV expectations are worked out by hand from BT.601 limited range (8-bit fixed point) for
known colours; a full-range or U/V-swapped conversion fails them.
"""

import math
import unittest

import numpy as np
import pyarrow as pa

import realsense_frames as frames


def yuyv(*macropixels, rows=1):
    """YUYV bytes of one row of (Y0, U, Y1, V) macropixels, repeated `rows` times."""
    row = [b for m in macropixels for b in m]
    return bytes(row * rows)


class YuyvToRgb(unittest.TestCase):
    def convert_pair(self, y0, u, y1, v):
        return frames.rgb_from_yuyv(yuyv((y0, u, y1, v)), 2, 1).tolist()[0]

    def test_known_colours(self):
        # (Y, U, V) of the BT.601 limited-range primaries and the RGB worked out by hand:
        # e.g. red: C=65, D=-38, E=112 → R=(298·65+409·112+128)>>8=255,
        # G=(19370+3800-23296+128)>>8=0, B=(19370-19608+128)>>8=-1 → 0.
        cases = {
            "red": ((81, 90, 240), [255, 0, 0]),
            "green": ((145, 54, 34), [0, 255, 1]),
            "blue": ((41, 240, 110), [0, 0, 255]),
            "black": ((16, 128, 128), [0, 0, 0]),
            "white": ((235, 128, 128), [255, 255, 255]),
            "grey": ((126, 128, 128), [128, 128, 128]),
            # Unsaturated: C=84, D=22, E=-38 → R=9618>>8, G=30864>>8, B=36512>>8.
            "teal": ((100, 150, 90), [37, 120, 142]),
        }
        for name, ((y, u, v), rgb) in cases.items():
            with self.subTest(name):
                self.assertEqual(self.convert_pair(y, u, y, v), [rgb, rgb])

    def test_two_pixels_share_chroma_and_keep_their_luma(self):
        # Byte order Y0 U Y1 V: black then white in one macropixel.
        self.assertEqual(self.convert_pair(16, 128, 235, 128), [[0, 0, 0], [255, 255, 255]])

    def test_limited_range_clamps(self):
        # Below black and above white (footroom/headroom) clamp rather than wrap.
        self.assertEqual(self.convert_pair(0, 128, 255, 128), [[0, 0, 0], [255, 255, 255]])

    def test_shape_rows_and_stride_padding(self):
        width, height, stride = 4, 2, 12  # 8 bytes of pixels, 4 of padding per row
        row0 = [81, 90, 81, 240, 41, 240, 41, 110] + [7, 7, 7, 7]
        row1 = [16, 128, 235, 128, 126, 128, 126, 128] + [9, 9, 9, 9]
        rgb = frames.rgb_from_yuyv(bytes(row0 + row1), width, height, stride)
        self.assertEqual(rgb.shape, (2, 4, 3))
        self.assertEqual(rgb.dtype, np.uint8)
        self.assertEqual(rgb[0].tolist(), [[255, 0, 0]] * 2 + [[0, 0, 255]] * 2)
        self.assertEqual(rgb[1].tolist(), [[0, 0, 0], [255, 255, 255]] + [[128, 128, 128]] * 2)

    def test_last_row_without_padding_is_accepted(self):
        # Some buffers end at the last pixel instead of a full stride.
        data = bytes([16, 128, 16, 128, 0, 0] + [235, 128, 235, 128])
        rgb = frames.rgb_from_yuyv(data, 2, 2, stride=6)
        self.assertEqual(rgb[1].tolist(), [[255, 255, 255]] * 2)

    def test_odd_width_is_refused(self):
        with self.assertRaisesRegex(frames.FrameError, "odd"):
            frames.rgb_from_yuyv(bytes(6), 3, 1)

    def test_wrong_size_is_refused(self):
        with self.assertRaisesRegex(frames.FrameError, r"has 15 bytes, expected 16"):
            frames.rgb_from_yuyv(bytes(15), 4, 2)


class RgbAndBgr(unittest.TestCase):
    def test_rgb8_passes_through(self):
        data = bytes(range(12))
        rgb = frames.rgb_from_rgb8(data, 2, 2)
        self.assertEqual(rgb.shape, (2, 2, 3))
        self.assertEqual(rgb.ravel().tolist(), list(range(12)))
        self.assertTrue(rgb.flags.c_contiguous)

    def test_bgr8_swaps_to_rgb(self):
        bgr = bytes([1, 2, 3, 10, 20, 30])
        rgb = frames.rgb_from_bgr8(bgr, 2, 1)
        self.assertEqual(rgb.tolist(), [[[3, 2, 1], [30, 20, 10]]])
        self.assertTrue(rgb.flags.c_contiguous)

    def test_bgr8_with_stride(self):
        data = bytes([1, 2, 3, 99, 99] + [4, 5, 6, 99, 99])
        rgb = frames.rgb_from_bgr8(data, 1, 2, stride=5)
        self.assertEqual(rgb.tolist(), [[[3, 2, 1]], [[6, 5, 4]]])

    def test_numpy_input(self):
        bgr = np.array([[[0, 0, 255]]], np.uint8)  # what pyrealsense2 hands out: H×W×3
        self.assertEqual(frames.to_rgb("bgr8", bgr, 1, 1).tolist(), [[[255, 0, 0]]])

    def test_wrong_sizes_are_refused(self):
        with self.assertRaisesRegex(frames.FrameError, "rgb8 frame 2×2 .* 11 bytes, expected 12"):
            frames.rgb_from_rgb8(bytes(11), 2, 2)
        with self.assertRaisesRegex(frames.FrameError, "bgr8 frame 2×2 .* has 13 bytes"):
            frames.rgb_from_bgr8(bytes(13), 2, 2)
        with self.assertRaisesRegex(frames.FrameError, "stride 5 bytes is shorter"):
            frames.rgb_from_rgb8(bytes(20), 2, 2, stride=5)
        with self.assertRaisesRegex(frames.FrameError, "empty"):
            frames.rgb_from_rgb8(b"", 0, 2)

    def test_unknown_format_is_refused(self):
        with self.assertRaisesRegex(frames.FrameError, "rgba8"):
            frames.to_rgb("rgba8", bytes(4), 1, 1)


class Depth(unittest.TestCase):
    def test_z16_is_little_endian_uint16(self):
        data = bytes([0xE8, 0x03, 0x00, 0x00, 0xFF, 0xFF])  # 1000, 0, 65535
        depth = frames.depth_from_z16(data, 3, 1)
        self.assertEqual(depth.dtype, np.uint16)
        self.assertEqual(depth.tolist(), [[1000, 0, 65535]])

    def test_z16_from_uint16_array_with_stride(self):
        raw = np.array([[1, 2, 77], [3, 4, 77]], np.uint16)  # 2 pixels + 1 padding per row
        depth = frames.depth_from_z16(raw, 2, 2, stride=6)
        self.assertEqual(depth.tolist(), [[1, 2], [3, 4]])

    def test_z16_from_a_strided_array(self):
        # A numpy slice (or pyrealsense2's buffer of padded rows) carries its own strides.
        raw = np.array([[1, 2, 77], [3, 4, 77]], np.uint16)[:, :2]
        self.assertEqual(frames.depth_from_z16(raw, 2, 2, stride=6).tolist(), [[1, 2], [3, 4]])

    def test_z16_wrong_size(self):
        with self.assertRaisesRegex(frames.FrameError, "z16 frame 2×2 .* has 6 bytes, expected 8"):
            frames.depth_from_z16(bytes(6), 2, 2)

    def test_depth_scale_accepts_realsense_units(self):
        for scale in (0.001, 0.00025, 1e-4, 0.01, 1e-6):
            with self.subTest(scale):
                self.assertEqual(frames.depth_scale(scale), scale)

    def test_depth_scale_refuses_what_is_no_depth_unit(self):
        for scale in (0.0, -0.001, math.nan, math.inf, 1.0, 0.02, 1e-7):
            with self.subTest(scale):
                with self.assertRaisesRegex(frames.FrameError, "Depth Units"):
                    frames.depth_scale(scale)

    def test_depth_metres(self):
        depth = np.array([[1000, 0], [2500, 4]], np.uint16)
        metres = frames.depth_metres(depth, 0.001)
        self.assertAlmostEqual(float(metres[0, 0]), 1.0, places=6)
        self.assertTrue(math.isnan(metres[0, 1]))
        self.assertAlmostEqual(float(metres[1, 0]), 2.5, places=6)
        self.assertAlmostEqual(float(frames.depth_metres(depth, 0.00025)[1, 1]), 0.001, places=7)


class Stamps(unittest.TestCase):
    HOST = 1_800_000_000_000_000_000

    def test_global_and_system_time_are_used(self):
        ms = self.HOST / 1e6 - 12.5  # captured 12.5 ms before it arrived
        for domain in ("global_time", "system_time"):
            with self.subTest(domain):
                stamp, source = frames.stamp_ns(domain, ms, self.HOST)
                self.assertEqual(source, "device")
                self.assertEqual(stamp, self.HOST - 12_500_000)

    def test_hardware_clock_falls_back_to_host(self):
        stamp = frames.stamp_ns("hardware_clock", 123456.0, self.HOST)
        self.assertEqual(stamp, (self.HOST, "host"))

    def test_implausible_device_time_falls_back_to_host(self):
        far = self.HOST / 1e6 - 60_000  # a minute off
        self.assertEqual(frames.stamp_ns("global_time", far, self.HOST), (self.HOST, "host"))
        self.assertEqual(frames.stamp_ns("global_time", math.nan, self.HOST), (self.HOST, "host"))


class Seq(unittest.TestCase):
    def test_follows_frame_numbers_and_keeps_gaps(self):
        seq = frames.SeqCounter()
        self.assertEqual([seq(n) for n in (5, 6, 8)], [5, 6, 8])

    def test_continues_after_a_reconnect(self):
        seq = frames.SeqCounter()
        seq(40)
        seq(41)
        seq.restart()
        self.assertEqual([seq(n) for n in (1, 2, 4)], [42, 43, 45])

    def test_never_goes_back(self):
        seq = frames.SeqCounter()
        seq(10)
        self.assertEqual([seq(n) for n in (3, 4)], [11, 12])


class Messages(unittest.TestCase):
    HOST = 1_800_000_000_000_000_000

    def raw(self, fmt, data, width, height, stride, domain="global_time"):
        return frames.RawFrame(
            fmt=fmt, data=data, width=width, height=height, stride=stride, number=17,
            domain=domain, timestamp_ms=self.HOST / 1e6 - 5, host_ns=self.HOST,
        )

    def test_colour_message_is_rgb8_image_contract(self):
        raw = self.raw("yuyv", yuyv((81, 90, 81, 240)), 2, 1, 4)
        data, meta = frames.colour_message(raw, "robot/head", 17)
        self.assertEqual(data.type, pa.uint8())
        self.assertEqual(data.to_pylist(), [255, 0, 0, 255, 0, 0])
        self.assertEqual(meta, {
            "encoding": "rgb8", "width": 2, "height": 1, "frame_id": "robot/head",
            "stamp_ns": self.HOST - 5_000_000, "seq": 17,
        })

    def test_depth_message_is_depth_contract(self):
        raw = self.raw("z16", np.array([[1000, 0]], np.uint16).tobytes(), 2, 1, 4, "hardware_clock")
        data, meta = frames.depth_message(raw, 0.001, "robot/head", 3)
        self.assertEqual(data.type, pa.uint16())
        self.assertEqual(data.to_pylist(), [1000, 0])
        self.assertEqual(meta["encoding"], "mono16")
        self.assertEqual(meta["depth_scale_m"], 0.001)
        self.assertIsInstance(meta["depth_scale_m"], float)
        self.assertEqual(meta["stamp_ns"], self.HOST)  # hardware clock: host receive time
        self.assertEqual((meta["width"], meta["height"], meta["seq"]), (2, 1, 3))

    def test_depth_message_refuses_a_bad_scale(self):
        raw = self.raw("z16", bytes(4), 2, 1, 4)
        with self.assertRaises(frames.FrameError):
            frames.depth_message(raw, 0.0, "robot/head", 0)

    def test_depth_message_refuses_colour(self):
        raw = self.raw("rgb8", bytes(6), 2, 1, 6)
        with self.assertRaisesRegex(frames.FrameError, "expected z16"):
            frames.depth_message(raw, 0.001, "robot/head", 0)


if __name__ == "__main__":
    unittest.main()
