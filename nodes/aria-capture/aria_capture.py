#!/usr/bin/env python3
"""`aria-capture`: Project Aria glasses as a dora source (the Python half of the Aria side).

Outputs, all on the device clock (or rebased onto the host's, CLOCK=host):
  image        RGB frames, Image contract (rgb8, sensor orientation, frame_id aria/camera-rgb)
  raw_gaze     eye gaze, Float64 [yaw_rad, pitch_rad, depth_m or 0] (gaze2act_aria::EyeGaze)
  calibration  the RGB camera's calibration as JSON (gaze2act_aria::AriaCalibration), first
               and then every CALIB_EVERY frames

`nodes/aria-view` (Rust) turns these into the ego view: upright frames, gaze in their pixels.

Also a tool:  bin/aria-capture write-calib --vrs FILE.vrs --out CALIB.json
              bin/aria-capture write-calib --live --device gen2 --out CALIB.json
See README.md for every setting.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from gaze2act_nodes import contracts, settings
from gaze2act_nodes.pacing import Pacer, Rebase

from aria_data import (
    RGB_FRAME_ID,
    AriaDataError,
    Frame,
    calibration_message,
    raw_gaze_message,
    read_vrs,
)


def log(level: str, message: str) -> None:
    # dora keeps each node's stderr in its log; one line per event, like the Rust nodes.
    print(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {level:5} aria-capture: {message}",
          file=sys.stderr, flush=True)


class Sender:
    def __init__(self, node, rebase: Rebase, calib_every: int):
        self.node = node
        self.rebase = rebase
        self.calib_every = calib_every
        self.calibration = None
        self.frames = 0
        self.gaze = 0

    def send_calibration(self, doc: dict) -> None:
        self.calibration = doc
        data, metadata = calibration_message(doc)
        self.node.send_output("calibration", data, metadata)

    def send(self, sample) -> None:
        stamp = self.rebase(sample.stamp_ns)
        if isinstance(sample, Frame):
            if self.calibration and self.calib_every and self.frames % self.calib_every == 0:
                self.send_calibration(self.calibration)
            data, metadata = contracts.image(sample.pixels, "rgb8", RGB_FRAME_ID, stamp, sample.seq)
            self.node.send_output("image", data, metadata)
            self.frames += 1
        else:
            sample.stamp_ns = stamp
            data, metadata = raw_gaze_message(sample)
            self.node.send_output("raw_gaze", data, metadata)
            self.gaze += 1


def stopped(node) -> bool:
    """Whether dora asked the node to stop (checked between samples, without waiting)."""
    event = node.next(timeout=0.0)
    return event is not None and event["type"] == "STOP"


def open_recording():
    path = settings.text("VRS")
    if not path:
        raise AriaDataError("SOURCE=vrs needs env VRS=<recording.vrs>")
    return read_vrs(path, settings.text("GAZE_CSV"))


def replay(node, sender: Sender, recording) -> int:
    path = recording.path
    speed = settings.number("SPEED", 1.0, minimum=0.0)
    loop = settings.flag("LOOP", False)
    log("INFO", f"replaying {path} ({recording.device}, {recording.num_frames} RGB frames, "
        f"{len(recording.gaze)} gaze samples, {recording.skipped_gaze} invalid skipped) "
        f"at speed {speed}{' in a loop' if loop else ''}")
    # Messages sent before dora's startup handshake with the receivers arrive late in a burst
    # (see nodes/replayer/README.md): wait first.
    time.sleep(settings.number("START_DELAY_S", 1.0, minimum=0.0))
    sender.send_calibration(recording.calibration)
    while True:
        pacer = Pacer(speed)
        for sample in recording.samples():
            pacer.wait(sample.stamp_ns)
            sender.send(sample)
            if stopped(node):
                return 0
        if not loop:
            break
        # A new pass starts a new device-time origin for the host clock.
        sender.rebase.reset()
    time.sleep(settings.number("LINGER_S", 0.5, minimum=0.0))
    return 0


def live(node, sender: Sender) -> int:
    from aria_live import LiveSource

    source = LiveSource(
        device=settings.choice("DEVICE", "gen2", ("gen1", "gen2")),
        serial=settings.text("SERIAL"),
        profile=settings.text("PROFILE"),
        interface=settings.choice("INTERFACE", "usb", ("usb", "wifi")),
        et_model=settings.text("ET_MODEL"),
    )
    log("INFO", f"streaming from Aria {source.device}")
    try:
        while not stopped(node):
            if source.calibration is not None and sender.calibration is None:
                sender.send_calibration(source.calibration)
            try:
                sample = source.samples.get(timeout=0.05)
            except Exception:  # queue.Empty
                continue
            if sender.calibration is None:
                continue  # nothing can be projected before the calibration
            sender.send(sample)
    finally:
        source.stop()
        if source.dropped:
            log("WARN", f"{source.dropped} samples dropped while the node was behind")
    return 0


def run_node() -> int:
    try:
        from dora import Node

        source = settings.choice("SOURCE", "vrs" if settings.text("VRS") else "live",
                                 ("vrs", "live"))
        clock = settings.choice("CLOCK", "host", ("host", "device"))
        calib_every = settings.integer("CALIB_EVERY", 30, minimum=0)
        # Open the recording before joining the dataflow: dora starts every node's clock at
        # its ready barrier, and opening a VRS takes a second or two.
        recording = open_recording() if source == "vrs" else None
        # pyarrow's first `pa.array` imports pandas (~3 s here): pay that before the barrier
        # too, not on the first message.
        calibration_message({})
        node = Node()
        sender = Sender(node, Rebase(clock == "host"), calib_every)
        code = replay(node, sender, recording) if recording else live(node, sender)
        log("INFO", f"done: {sender.frames} frames, {sender.gaze} gaze samples sent")
        return code
    except (AriaDataError, settings.SettingError, contracts.ContractError) as e:
        log("ERROR", str(e))
        return 1


def write_calib(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="aria-capture write-calib",
        description="Write the RGB calibration JSON that `gaze2act aria project --calib` and "
        "aria-view's CALIB read, from a VRS file or live glasses.")
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--vrs", help="an Aria VRS recording")
    where.add_argument("--live", action="store_true", help="the connected glasses")
    parser.add_argument("--device", choices=("gen1", "gen2"), default="gen2")
    parser.add_argument("--out", required=True, help="where to write CALIB.json")
    args = parser.parse_args(argv)
    try:
        if args.vrs:
            from projectaria_tools.core import data_provider

            from aria_data import calibration_doc

            provider = data_provider.create_vrs_data_provider(args.vrs)
            if provider is None or provider.get_device_calibration() is None:
                raise AriaDataError(f"{args.vrs}: not a VRS file with a device calibration")
            device = str(provider.get_device_version()).rsplit(".", 1)[-1].lower()
            doc = calibration_doc(provider.get_device_calibration(), device)
        else:
            from aria_live import LiveSource

            source = LiveSource(args.device, None, None, "usb", settings.text("ET_MODEL"))
            deadline = time.monotonic() + 10
            while source.calibration is None and time.monotonic() < deadline:
                time.sleep(0.1)
            source.stop()
            if source.calibration is None:
                raise AriaDataError("the glasses sent no calibration within 10 s")
            doc = source.calibration
    except AriaDataError as e:
        print(f"aria-capture write-calib: {e}", file=sys.stderr)
        return 1
    with open(args.out, "w") as f:
        json.dump(doc, f, indent=1)
    print(f"wrote {args.out} ({doc['device']}, {doc['image_size'][0]}×{doc['image_size'][1]})")
    return 0


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "write-calib":
        sys.exit(write_calib(sys.argv[2:]))
    sys.exit(run_node())
