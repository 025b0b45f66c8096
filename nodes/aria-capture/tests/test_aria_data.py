"""aria_data on the real Aria recordings of the fixtures folder (GAZE2ACT_ARIA_FIXTURES)."""

import json
import os
import unittest
from pathlib import Path

import numpy as np

from aria_data import AriaDataError, Frame, RawGaze, raw_gaze_message, read_vrs

FIXTURES = Path(os.environ.get("GAZE2ACT_ARIA_FIXTURES", ""))


def fixture(name: str) -> str:
    path = FIXTURES / name
    if not path.is_file():
        raise unittest.SkipTest(f"set GAZE2ACT_ARIA_FIXTURES to the folder with {name}")
    return str(path)


class Gen1(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.recording = read_vrs(
            fixture("gen1_everyday_activities.vrs"),
            fixture("gen1_everyday_activities_general_eye_gaze.csv"),
        )

    def test_calibration_is_the_one_projectaria_tools_used_for_the_golden(self):
        golden = json.loads(Path(fixture("gen1_gaze_to_rgb_pixel_golden.json")).read_text())
        doc = self.recording.calibration
        self.assertEqual(doc["device"], "gen1")
        self.assertEqual(doc["image_size"], golden["image_size"])
        self.assertEqual(doc["rgb_model"], golden["rgb_model"])
        np.testing.assert_allclose(doc["rgb_params_f_cx_cy_k0-5_p0p1_s0-3"],
                                   golden["rgb_params_f_cx_cy_k0-5_p0p1_s0-3"], rtol=0, atol=1e-12)
        for key in ("T_device_rgb", "T_device_cpf"):
            np.testing.assert_allclose(doc[key], golden[key], rtol=0, atol=1e-9)
        self.assertAlmostEqual(doc["valid_radius"], golden["valid_radius"])

    def test_frames_and_mps_gaze_interleave_on_the_device_clock(self):
        samples = list(self.recording.samples())
        frames = [s for s in samples if isinstance(s, Frame)]
        gaze = [s for s in samples if isinstance(s, RawGaze)]
        self.assertEqual(len(frames), 8)
        self.assertEqual(len(gaze), 4)
        self.assertEqual(frames[0].pixels.shape, (1408, 1408, 3))
        stamps = [s.stamp_ns for s in samples]
        self.assertEqual(stamps, sorted(stamps))
        # MPS CSV: tracking_timestamp_us 86435306, yaw -0.36566 rad, empty depth.
        self.assertEqual(gaze[0].stamp_ns, 86_435_306_000)
        self.assertAlmostEqual(gaze[0].yaw_rad, -0.36566, places=5)
        self.assertIsNone(gaze[0].depth_m)
        self.assertEqual(gaze[0].source, "mps")
        # The gaze sample falls between frames 1 (86.4352 s) and 2 (86.4852 s).
        self.assertLess(frames[1].stamp_ns, gaze[0].stamp_ns)
        self.assertLess(gaze[0].stamp_ns, frames[2].stamp_ns)

    def test_gen1_without_mps_gaze_says_what_it_needs(self):
        with self.assertRaises(AriaDataError) as raised:
            read_vrs(fixture("gen1_everyday_activities.vrs"))
        self.assertIn("GAZE_CSV", str(raised.exception))


class Gen2(unittest.TestCase):
    def test_on_device_gaze_starts_at_the_combined_origin(self):
        recording = read_vrs(fixture("gen2_unit_test_with_gaze.vrs"))
        self.assertEqual(recording.device, "gen2")
        self.assertEqual(recording.calibration["image_size"], [2016, 1512])
        gaze = recording.gaze
        self.assertGreater(len(gaze), 0)
        first = gaze[0]
        self.assertEqual(first.source, "device")
        self.assertGreater(first.depth_m, 0.1)
        self.assertGreater(abs(first.origin_cpf[0]), 0.005)  # ~18 mm: not the CPF origin
        data, metadata = raw_gaze_message(first)
        self.assertEqual(len(data), 3)
        self.assertEqual(len(metadata["origin_cpf"]), 3)
        self.assertEqual(metadata["stamp_ns"], first.stamp_ns)


class BadInput(unittest.TestCase):
    def test_a_file_that_is_not_vrs_is_a_named_error(self):
        import tempfile

        with tempfile.NamedTemporaryFile(suffix=".vrs") as f:
            f.write(b"not a vrs file")
            f.flush()
            with self.assertRaises(AriaDataError) as raised:
                read_vrs(f.name)
            self.assertIn(f.name, str(raised.exception))


if __name__ == "__main__":
    unittest.main()
