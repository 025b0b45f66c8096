"""dora node: the robot camera, an Intel RealSense, through Intel's pyrealsense2.

Sends `robot_image` (Image contract, rgb8) and, with DEPTH on, `robot_depth` (depth contract,
mono16). Settings: realsense_settings.py; ports, contracts and behaviour: README.md.

No camera is not a crash: the node logs once what it looked for and how to check the camera,
then looks again every RETRY_S seconds until the dataflow stops it (NO_DEVICE=exit fails
instead). A stream that stalls or a camera that is unplugged is logged and reopened.
"""

from __future__ import annotations

import sys
import time

from gaze2act_nodes import contracts, settings

import realsense_frames as frames
from realsense_camera import DeviceInfo, RealSense, UnsupportedMode
from realsense_settings import Settings

#: Longest wait for one frame before the loop looks at dora's events again.
POLL_MS = 100

#: Exit codes: settings or installation wrong (not fixed by waiting), no camera with NO_DEVICE=exit.
EXIT_CONFIG = 2
EXIT_NO_DEVICE = 1


class Events:
    """dora's event stream, read between frames: the node has no inputs, only Stop matters."""

    def __init__(self, node):
        self.node = node
        self.stopped = False

    def poll(self) -> bool:
        """Handles what has arrived, without waiting; True once the node should stop."""
        while not self.stopped:
            event = self.node.try_recv()
            if event is None:
                break
            self._handle(event)
        return self.stopped

    def wait(self, seconds: float) -> bool:
        """Sleeps up to `seconds`, waking for Stop; True once the node should stop."""
        deadline = time.monotonic() + seconds
        while not self.stopped:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            event = self.node.next(timeout=left)
            if event is None:
                # The event stream ended: dora is done with this node.
                self.stopped = True
            elif not _is_timeout(event):
                self._handle(event)
        return self.stopped

    def _handle(self, event: dict) -> None:
        kind = event.get("type")
        if kind == "STOP":
            self.stopped = True
        elif kind == "ERROR":
            self.node.log_warn(f"dora event stream error: {event.get('error', '').splitlines()[0]}")
        elif kind == "INPUT":
            self.node.log_warn(
                f"input `{event.get('id')}` ignored: realsense-capture takes no inputs"
            )


def _is_timeout(event: dict) -> bool:
    # dora 1.1's Python `next(timeout=…)` reports an expired timeout as an ERROR event.
    return event.get("type") == "ERROR" and "timed out" in str(event.get("error", ""))


def no_device_message(config: Settings, found: list[DeviceInfo], library: str = "") -> str:
    """What was looked for, what was found, and how to check the camera."""
    librealsense = f"librealsense {library}".strip()
    wanted = f"to stream {config.describe()}"
    if config.serial and found:
        what = (
            f"no RealSense with serial {config.serial} is connected: {librealsense} found "
            f"{', '.join(str(d) for d in found)} (set SERIAL to one of them) {wanted}"
        )
    else:
        serial = f" with serial {config.serial}" if config.serial else ""
        what = (
            f"no RealSense device is connected: {librealsense} found no camera{serial} {wanted}"
        )
    then = (
        f"looking again every {config.retry_s:g} s until the dataflow stops "
        "(NO_DEVICE=exit fails instead)"
        if config.no_device == "wait"
        else "exiting (NO_DEVICE=exit)"
    )
    return (
        f"{what}. Check: `rs-enumerate-devices` lists the camera and `lsusb -d 8086:` shows it "
        "on the bus; plug it into a USB 3 port with a USB 3 cable; without root, Intel's udev "
        f"rules (99-realsense-libusb.rules) must be installed. Now {then}."
    )


class Capture:
    """Sends the frames of one streaming session; the seq counters live on across sessions."""

    def __init__(self, node, config: Settings):
        self.node = node
        self.config = config
        self.colour_seq = frames.SeqCounter()
        self.depth_seq = frames.SeqCounter()
        self.device: DeviceInfo | None = None
        #: Frames sent in this session.
        self.sent = 0
        self._stamp_source: str | None = None

    def new_session(self, device: DeviceInfo) -> None:
        self.colour_seq.restart()
        self.depth_seq.restart()
        self.device = device
        self.sent = 0
        self._stamp_source = None

    def send(self, colour, depth, depth_scale: float | None) -> None:
        """Sends what came in; a frame that breaks its contract is logged and dropped."""
        c = self.config
        if self.sent == 0:
            # Logged at the first frame, not at start: a camera that opens but never
            # delivers does not claim to be streaming on every retry.
            self.node.log_info(f"streaming {c.describe()} from {self.device}")
        self.sent += 1
        if colour is not None:
            self._log_stamp_source(colour)
            self._send(
                "robot_image",
                lambda: frames.colour_message(colour, c.frame_id, self.colour_seq(colour.number)),
            )
        if depth is not None:
            self._send(
                "robot_depth",
                lambda: frames.depth_message(
                    depth, depth_scale, c.depth_frame_id, self.depth_seq(depth.number)
                ),
            )

    def _send(self, output: str, build) -> None:
        try:
            data, metadata = build()
        except (frames.FrameError, contracts.ContractError) as e:
            self.node.log_warn(f"{output} frame dropped: {e}")
            return
        self.node.send_output(output, data, metadata)

    def _log_stamp_source(self, colour) -> None:
        source = colour.stamp()[1]
        if source != self._stamp_source:
            self._stamp_source = source
            if source == "device":
                self.node.log_info(f"stamp_ns: the camera's {colour.domain} (host UNIX clock)")
            else:
                self.node.log_info(
                    f"stamp_ns: host receive time (the camera's timestamps are {colour.domain}, "
                    "not on the host clock)"
                )


def pick_device(config: Settings, found: list[DeviceInfo]) -> DeviceInfo | None:
    if config.serial:
        return next((d for d in found if d.serial == config.serial), None)
    return found[0] if found else None


class OnceLog:
    """Logs a message once while it stays the same, so a retry loop does not flood the log."""

    def __init__(self, node):
        self.node = node
        self.last: str | None = None

    def error(self, message: str) -> None:
        if message != self.last:
            self.node.log_error(message)
            self.last = message

    def info(self, message: str) -> None:
        if message != self.last:
            self.node.log_info(message)
            self.last = message

    def clear(self) -> None:
        self.last = None


def run(node, camera, config: Settings) -> int:
    """The node's life: find the camera, stream until it stalls or goes, repeat until Stop."""
    events = Events(node)
    capture = Capture(node, config)
    problems = OnceLog(node)
    warned_usb2 = set()
    while not events.poll():
        try:
            found = camera.devices()
        except RuntimeError as e:
            problems.error(f"listing RealSense devices failed ({e}); trying again")
            events.wait(config.retry_s)
            continue
        device = pick_device(config, found)
        if device is None:
            problems.error(no_device_message(config, found, camera.library))
            if config.no_device == "exit":
                return EXIT_NO_DEVICE
            events.wait(config.retry_s)
            continue
        try:
            camera.start(device)
        except UnsupportedMode as e:
            node.log_error(str(e))
            return EXIT_CONFIG
        except RuntimeError as e:
            problems.error(
                f"could not start {device} ({e}); trying again every {config.retry_s:g} s"
            )
            events.wait(config.retry_s)
            continue
        if len(found) > 1 and not config.serial:
            problems.info(
                f"{len(found)} RealSense cameras connected ({', '.join(str(d) for d in found)}): "
                f"using {device.serial}; set SERIAL to choose"
            )
        if device.usb and device.usb.startswith("2") and device.serial not in warned_usb2:
            warned_usb2.add(device.serial)
            node.log_warn(
                f"{device} is on USB {device.usb}: USB 2 offers fewer modes and drops frames; "
                "use a USB 3 port and cable"
            )
        capture.new_session(device)
        try:
            stopped_because = stream(events, camera, capture, config)
        finally:
            camera.stop()
        if stopped_because:
            if capture.sent:
                problems.clear()  # it streamed: a new stall is news even if worded the same
            problems.error(stopped_because)
    return 0


def stream(events: Events, camera, capture: Capture, config: Settings) -> str | None:
    """Sends frames until Stop (returns None) or until the camera stalls or fails (returns why;
    the caller reopens it)."""
    last_frame = time.monotonic()
    while not events.poll():
        try:
            got = camera.read(POLL_MS)
        except RuntimeError as e:
            return f"the camera stopped streaming ({e}): reopening it"
        now = time.monotonic()
        if got is None:
            if (now - last_frame) * 1000 >= config.frame_timeout_ms:
                return (
                    f"no frame for {config.frame_timeout_ms} ms (unplugged? USB reset or "
                    "power?): reopening the camera"
                )
            continue
        last_frame = now
        capture.send(*got, camera.depth_scale)
    return None


def check_outputs(node, config: Settings) -> str | None:
    """A problem with the dataflow's `outputs:` for this node, or None."""
    declared = node.node_config().get("outputs") or []
    needed = ["robot_image"] + (["robot_depth"] if config.depth else [])
    missing = [o for o in needed if o not in declared]
    if missing:
        return (
            f"outputs {missing} are not declared for this node in the dataflow YAML "
            f"(it has {declared}): add them under `outputs:`"
            + (" or leave DEPTH off" if "robot_depth" in missing else "")
        )
    return None


def main() -> int:
    try:
        config = Settings.from_env()
    except settings.SettingError as e:
        print(f"realsense-capture: {e}", file=sys.stderr)
        return EXIT_CONFIG
    try:
        import pyrealsense2 as rs
    except ImportError as e:
        print(
            f"realsense-capture: Intel's pyrealsense2 cannot be loaded ({e}). It needs the "
            "Debian package libusb-1.0-0 and PyPI pyrealsense2 in "
            "$GAZE2ACT_DEPS/python-devices: run scripts/setup.sh",
            file=sys.stderr,
        )
        return EXIT_CONFIG
    from dora import Node

    try:
        node = Node()
    except RuntimeError as e:
        print(
            f"realsense-capture: not started by dora ({str(e).splitlines()[0]}): "
            "run it from a dataflow (`dora run dataflow.yml`)",
            file=sys.stderr,
        )
        return EXIT_CONFIG
    problem = check_outputs(node, config)
    if problem:
        node.log_error(problem)
        return EXIT_CONFIG
    try:
        camera = RealSense(rs, config)
    except RuntimeError as e:
        node.log_error(
            f"librealsense could not start ({e}): is USB reachable here (/dev/bus/usb in a "
            "container)?"
        )
        return EXIT_CONFIG
    return run(node, camera, config)


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(130)
