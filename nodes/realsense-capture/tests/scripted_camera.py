"""The RealSense node's loop, in a real dataflow, with a scripted camera in place of a device.

tests/python_nodes.rs starts it under `dora run` (with the launcher's PYTHONPATH) to check that
what the node sends decodes in Rust: FRAMES YUYV frames, left half red and right half blue, and
Z16 depth rising by 1 unit per pixel, at ~30 fps; then nothing until the dataflow stops.
"""

import time

from dora import Node

import realsense_capture
from realsense_camera import DeviceInfo
from realsense_frames import RawFrame
from realsense_settings import Settings

FRAMES = 5
WIDTH, HEIGHT = 64, 48
RED, BLUE = (81, 90, 81, 240), (41, 240, 41, 110)  # YUYV macropixels, BT.601 limited range


class ScriptedCamera:
    library = "scripted"
    depth_scale = 0.001

    def __init__(self):
        half = [RED] * (WIDTH // 4) + [BLUE] * (WIDTH // 4)
        self.yuyv = bytes(b for m in half for b in m) * HEIGHT
        self.depth = b"".join(i.to_bytes(2, "little") for i in range(WIDTH * HEIGHT))
        self.sent = 0

    def devices(self):
        return [DeviceInfo("Scripted D435", "000000000000", "3.2")]

    def start(self, device):
        pass

    def read(self, timeout_ms):
        if self.sent >= FRAMES:
            time.sleep(timeout_ms / 1000)
            return None
        time.sleep(1 / 30)
        self.sent += 1
        host_ns = time.time_ns()

        def frame(fmt, data):
            return RawFrame(fmt, data, WIDTH, HEIGHT, WIDTH * 2, 100 + self.sent,
                            "global_time", host_ns / 1e6 - 3.0, host_ns)

        return frame("yuyv", self.yuyv), frame("z16", self.depth)

    def stop(self):
        pass


def main():
    config = Settings(
        width=WIDTH, height=HEIGHT, fmt="yuyv", depth=True,
        depth_width=WIDTH, depth_height=HEIGHT, frame_timeout_ms=600_000,
    )
    node = Node()
    return realsense_capture.run(node, ScriptedCamera(), config)


if __name__ == "__main__":
    raise SystemExit(main())
