"""gaze2act_nodes.contracts builds what crates/messages decodes (DESIGN.md §2)."""

import math
import unittest

import numpy as np
import pyarrow as pa

from gaze2act_nodes import contracts


class Image(unittest.TestCase):
    def test_rgb8_payload_and_metadata(self):
        pixels = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
        data, meta = contracts.image(pixels, "rgb8", "robot/head", 1_700_000_000_000_000_123, 9)
        self.assertEqual(data.type, pa.uint8())
        self.assertEqual(data.null_count, 0)
        self.assertEqual(data.to_pylist(), list(range(18)))  # row-major HWC
        self.assertEqual(meta, {
            "encoding": "rgb8", "width": 3, "height": 2, "frame_id": "robot/head",
            "stamp_ns": 1_700_000_000_000_000_123, "seq": 9,
        })
        for key in ("width", "height", "stamp_ns", "seq"):
            self.assertIs(type(meta[key]), int, key)  # dora sends Python ints as Integer

    def test_payload_is_a_copy(self):
        pixels = np.zeros((1, 1, 3), np.uint8)
        data, _ = contracts.image(pixels, "rgb8", "cam", 0, 0)
        pixels[:] = 200  # a capture loop may reuse its buffer
        self.assertEqual(data.to_pylist(), [0, 0, 0])

    def test_non_contiguous_pixels_are_laid_out_row_major(self):
        bgr = np.array([[[1, 2, 3], [4, 5, 6]]], np.uint8)
        data, _ = contracts.image(bgr[:, :, ::-1], "rgb8", "cam", 0, 0)
        self.assertEqual(data.to_pylist(), [3, 2, 1, 6, 5, 4])

    def test_mono8_from_2d(self):
        data, meta = contracts.image(np.zeros((4, 5), np.uint8), "mono8", "cam", 0, 0)
        self.assertEqual((len(data), meta["width"], meta["height"]), (20, 5, 4))

    def test_refusals_name_the_problem(self):
        cases = [
            ((np.zeros((2, 2, 3), np.uint8), "rgba8"), "encoding"),
            ((np.zeros((2, 2, 3), np.uint16), "rgb8"), "uint8"),
            ((np.zeros((2, 2, 4), np.uint8), "rgb8"), "do not fit"),
            ((np.zeros((0, 2, 3), np.uint8), "rgb8"), "empty"),
        ]
        for (pixels, encoding), needle in cases:
            with self.subTest(needle):
                with self.assertRaisesRegex(contracts.ContractError, needle):
                    contracts.image(pixels, encoding, "cam", 0, 0)
        with self.assertRaisesRegex(contracts.ContractError, "negative"):
            contracts.image(np.zeros((1, 1, 3), np.uint8), "rgb8", "cam", -1, 0)


class DepthImage(unittest.TestCase):
    def test_payload_and_metadata(self):
        depth = np.array([[0, 1000, 65535]], np.uint16)
        data, meta = contracts.depth_image(depth, 0.001, "robot/head", 42, 7)
        self.assertEqual(data.type, pa.uint16())
        self.assertEqual(data.to_pylist(), [0, 1000, 65535])
        self.assertEqual(meta, {
            "encoding": "mono16", "width": 3, "height": 1, "depth_scale_m": 0.001,
            "frame_id": "robot/head", "stamp_ns": 42, "seq": 7,
        })
        self.assertIs(type(meta["depth_scale_m"]), float)  # dora Float, not Integer

    def test_scale_must_be_positive_and_finite(self):
        depth = np.zeros((1, 1), np.uint16)
        for scale in (0.0, -0.001, math.nan, math.inf):
            with self.subTest(scale):
                with self.assertRaisesRegex(contracts.ContractError, "depth_scale_m"):
                    contracts.depth_image(depth, scale, "cam", 0, 0)

    def test_only_2d_uint16(self):
        for depth in (np.zeros((1, 1), np.float32), np.zeros((1, 1, 1), np.uint16)):
            with self.subTest(str(depth.dtype) + str(depth.shape)):
                with self.assertRaisesRegex(contracts.ContractError, "H×W uint16"):
                    contracts.depth_image(depth, 0.001, "cam", 0, 0)
        with self.assertRaisesRegex(contracts.ContractError, "empty"):
            contracts.depth_image(np.zeros((0, 4), np.uint16), 0.001, "cam", 0, 0)


if __name__ == "__main__":
    unittest.main()
