"""The node's loop against a fake camera and a fake dora node: no device, stalls, failures, stop."""

import os
import time
import unittest
from unittest import mock

from gaze2act_nodes import settings

import realsense_capture as node_main
from realsense_camera import DeviceInfo, UnsupportedMode
from realsense_frames import RawFrame
from realsense_settings import Settings

TIMEOUT = {"type": "ERROR", "error": "Timeout event stream error: Receiver timed out"}
STOP = {"type": "STOP", "id": "MANUAL"}
D435 = DeviceInfo("Intel RealSense D435", "012345678901", "3.2")


class FakeNode:
    """dora.Node as the loop uses it: Stop comes after `polls` non-blocking reads or `waits`
    blocking ones, whichever is first."""

    def __init__(self, polls=1000, waits=1000, outputs=("robot_image",)):
        self.polls, self.waits = polls, waits
        self.outputs = {}
        self.logs = []
        self._outputs = list(outputs)

    def try_recv(self):
        self.polls -= 1
        return STOP if self.polls < 0 else None

    def next(self, timeout=None):
        self.waits -= 1
        if self.waits < 0:
            return STOP
        time.sleep(timeout)  # as dora does before it reports the timeout
        return TIMEOUT

    def send_output(self, output_id, data, metadata=None):
        self.outputs.setdefault(output_id, []).append((data, metadata))

    def node_config(self):
        return {"inputs": {}, "outputs": self._outputs}

    def log_error(self, message):
        self.logs.append(("error", message))

    def log_warn(self, message):
        self.logs.append(("warn", message))

    def log_info(self, message):
        self.logs.append(("info", message))

    def messages(self, level):
        return [m for lvl, m in self.logs if lvl == level]


def colour_frame(number, host_ns=1_800_000_000_000_000_000):
    return RawFrame(
        fmt="rgb8", data=bytes([number % 256] * 12), width=2, height=2, stride=6,
        number=number, domain="global_time", timestamp_ms=host_ns / 1e6, host_ns=host_ns,
    )


class FakeCamera:
    """Plays a script: `devices` answers per call (the last one repeats), `sessions` a list of
    frames per start (an exception = the device failing; after the last, nothing comes)."""

    library = "2.59.1"

    def __init__(self, devices, sessions=(), start_error=None):
        self._devices = list(devices)
        self._sessions = list(sessions)
        self._start_error = start_error
        self.starts = 0
        self.stops = 0
        self.depth_scale = None
        self._frames = []

    def devices(self):
        return self._devices.pop(0) if len(self._devices) > 1 else self._devices[0]

    def start(self, device):
        if self._start_error:
            raise self._start_error
        self.starts += 1
        self._frames = list(self._sessions.pop(0)) if self._sessions else []

    def read(self, timeout_ms):
        if not self._frames:
            time.sleep(timeout_ms / 1000)  # as librealsense waits for a frame that never comes
            return None
        item = self._frames.pop(0)
        if isinstance(item, Exception):
            raise item
        return (item, None)

    def stop(self):
        self.stops += 1


def config(**overrides):
    values = {"retry_s": 0.1, "frame_timeout_ms": 100}
    values.update(overrides)
    return Settings(**values)


class NoDevice(unittest.TestCase):
    def test_waits_logging_once_until_stopped(self):
        node = FakeNode(waits=5)
        code = node_main.run(node, FakeCamera([[]]), config())
        self.assertEqual(code, 0)
        errors = node.messages("error")
        self.assertEqual(len(errors), 1, errors)  # six looks, one message
        self.assertIn("no RealSense device is connected", errors[0])
        self.assertIn("librealsense 2.59.1", errors[0])
        self.assertIn("rs-enumerate-devices", errors[0])
        self.assertIn("USB 3", errors[0])
        self.assertIn("looking again every 0.1 s", errors[0])
        self.assertEqual(node.outputs, {})

    def test_exit_choice_fails_at_once(self):
        node = FakeNode()
        code = node_main.run(node, FakeCamera([[]]), config(no_device="exit"))
        self.assertEqual(code, node_main.EXIT_NO_DEVICE)
        self.assertIn("exiting (NO_DEVICE=exit)", node.messages("error")[0])

    def test_wrong_serial_names_what_is_there(self):
        node = FakeNode(waits=1)
        node_main.run(node, FakeCamera([[D435]]), config(serial="999"))
        (error,) = node.messages("error")
        self.assertIn("no RealSense with serial 999", error)
        self.assertIn("012345678901", error)
        self.assertIn("set SERIAL", error)

    def test_camera_plugged_in_later_streams(self):
        node = FakeNode(polls=8)
        camera = FakeCamera([[], [], [D435]], sessions=[[colour_frame(1), colour_frame(2)]])
        self.assertEqual(node_main.run(node, camera, config()), 0)
        self.assertEqual(len(node.outputs["robot_image"]), 2)
        self.assertTrue(any("streaming colour 640×480 rgb8" in m for m in node.messages("info")))


class Streaming(unittest.TestCase):
    def test_frames_become_images_with_device_stamps_and_seq(self):
        node = FakeNode(polls=4)
        camera = FakeCamera([[D435]], sessions=[[colour_frame(7), colour_frame(8)]])
        node_main.run(node, camera, config())
        sent = node.outputs["robot_image"]
        self.assertEqual([meta["seq"] for _, meta in sent], [7, 8])
        self.assertEqual(sent[0][1]["stamp_ns"], 1_800_000_000_000_000_000)
        self.assertEqual(sent[0][1]["frame_id"], "robot/head")
        self.assertEqual(sent[0][0].to_pylist(), [7] * 12)
        self.assertEqual(camera.stops, 1)

    def test_a_stall_reopens_and_seq_continues(self):
        node = FakeNode(polls=8)
        stalled = [colour_frame(40), colour_frame(41)]  # then nothing: frame timeout
        camera = FakeCamera([[D435]], sessions=[stalled, [colour_frame(1)]])
        node_main.run(node, camera, config())
        self.assertGreaterEqual(camera.starts, 2)
        self.assertTrue(any("no frame for 100 ms" in m for m in node.messages("error")))
        seqs = [meta["seq"] for _, meta in node.outputs["robot_image"]]
        self.assertEqual(seqs[:3], [40, 41, 42])

    def test_a_camera_that_never_delivers_is_reported_once(self):
        node = FakeNode(polls=12)
        camera = FakeCamera([[D435]])  # opens every time, never sends a frame
        node_main.run(node, camera, config())
        self.assertGreaterEqual(camera.starts, 3)
        self.assertEqual(len(node.messages("error")), 1, node.logs)
        self.assertFalse(any("streaming" in m for m in node.messages("info")), node.logs)

    def test_a_device_error_reopens(self):
        node = FakeNode(polls=6)
        failing = [colour_frame(1), RuntimeError("Frame didn't arrive within 100")]
        camera = FakeCamera([[D435]], sessions=[failing, [colour_frame(1)]])
        self.assertEqual(node_main.run(node, camera, config()), 0)
        self.assertEqual(camera.starts, 2)
        self.assertTrue(any("stopped streaming" in m for m in node.messages("error")))
        self.assertEqual(len(node.outputs["robot_image"]), 2)

    def test_a_broken_frame_is_dropped_not_fatal(self):
        node = FakeNode(polls=4)
        short = RawFrame("rgb8", bytes(5), 2, 2, 6, 1, "global_time", 0.0, 1)
        camera = FakeCamera([[D435]], sessions=[[short, colour_frame(2)]])
        node_main.run(node, camera, config())
        self.assertEqual(len(node.outputs["robot_image"]), 1)
        self.assertTrue(any("robot_image frame dropped" in m for m in node.messages("warn")))

    def test_usb2_is_warned_about(self):
        node = FakeNode(polls=1)
        node_main.run(node, FakeCamera([[D435._replace(usb="2.1")]]), config())
        self.assertTrue(any("USB 2.1" in m for m in node.messages("warn")))

    def test_unsupported_mode_is_a_configuration_error(self):
        node = FakeNode()
        camera = FakeCamera([[D435]], start_error=UnsupportedMode("cannot stream 7×7"))
        self.assertEqual(node_main.run(node, camera, config()), node_main.EXIT_CONFIG)
        self.assertEqual(node.messages("error"), ["cannot stream 7×7"])

    def test_start_failure_retries(self):
        node = FakeNode(waits=3)
        camera = FakeCamera([[D435]], start_error=RuntimeError("xioctl(VIDIOC_S_FMT) failed"))
        self.assertEqual(node_main.run(node, camera, config()), 0)
        (error,) = node.messages("error")
        self.assertIn("could not start", error)


class Setup(unittest.TestCase):
    def test_depth_needs_its_output_declared(self):
        problem = node_main.check_outputs(FakeNode(), config(depth=True))
        self.assertIn("robot_depth", problem)
        self.assertIsNone(node_main.check_outputs(
            FakeNode(outputs=("robot_image", "robot_depth")), config(depth=True)
        ))

    def test_settings_defaults(self):
        with mock.patch.dict(os.environ, {}, clear=True):
            s = Settings.from_env()
        self.assertEqual((s.width, s.height, s.fps, s.fmt), (640, 480, 30, "rgb8"))
        self.assertFalse(s.depth)
        self.assertEqual(s.frame_id, "robot/head")
        self.assertEqual(s.depth_frame_id, "robot/head")
        self.assertIsNone(s.serial)
        self.assertEqual(s.no_device, "wait")

    def test_settings_from_env(self):
        env = {"WIDTH": "1280", "HEIGHT": "720", "FPS": "15", "FORMAT": "YUYV", "DEPTH": "on",
               "ALIGN_DEPTH": "false", "SERIAL": "0123", "FRAME_ID": "g1/head_camera"}
        with mock.patch.dict(os.environ, env, clear=True):
            s = Settings.from_env()
        self.assertEqual((s.width, s.height, s.fps, s.fmt), (1280, 720, 15, "yuyv"))
        self.assertEqual((s.depth_width, s.depth_height), (1280, 720))
        self.assertTrue(s.depth)
        self.assertEqual(s.depth_frame_id, "g1/head_camera/depth")
        self.assertEqual(s.serial, "0123")

    def test_bad_settings_name_the_variable(self):
        cases = (
            ({"FORMAT": "mjpeg"}, "FORMAT"),
            ({"FPS": "0"}, "FPS"),
            ({"DEPTH": "maybe"}, "DEPTH"),
            ({"FORMAT": "yuyv", "WIDTH": "641"}, "odd"),
            ({"NO_DEVICE": "panic"}, "NO_DEVICE"),
        )
        for env, needle in cases:
            with self.subTest(env), mock.patch.dict(os.environ, env, clear=True):
                with self.assertRaisesRegex(settings.SettingError, needle):
                    Settings.from_env()


if __name__ == "__main__":
    unittest.main()
