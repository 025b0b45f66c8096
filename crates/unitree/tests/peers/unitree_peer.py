"""A robot stand-in on Unitree's own Python SDK (unitree_sdk2py, over CycloneDDS): the DDS peer
of crates/unitree/tests/interop.rs.

    PYTHONPATH=$GAZE2ACT_DEPS/python-unitree python3 unitree_peer.py DOMAIN IFACE SECONDS

- publishes rt/lowstate (LowState_, Unitree's CRC) at 500 Hz: tick counts up, motor i's q is
  0.01 * i, mode_machine 5;
- subscribes rt/arm_sdk (LowCmd_) and rt/dex3/left/cmd (HandCmd_) and checks every command's
  CRC with Unitree's CRC code;
- prints "ready" once its channels exist, then one JSON line when the test's last command
  (reserve[0] == 0xFFFF) arrives or SECONDS pass.

With CYCLONEDDS_URI set (an XML string), it replaces the SDK's own CycloneDDS XML: the SDK hands
its XML to the domain itself, so CycloneDDS never reads the variable. That is how
crates/unitree/README.md tells users to get prompt discovery on one host.
"""
import json
import os
import sys
import threading
import time

import unitree_sdk2py.core.channel as channel
from unitree_sdk2py.core.channel import ChannelFactoryInitialize, ChannelPublisher, ChannelSubscriber
from unitree_sdk2py.idl.default import unitree_hg_msg_dds__LowState_
from unitree_sdk2py.idl.unitree_hg.msg.dds_ import HandCmd_, LowCmd_, LowState_
from unitree_sdk2py.utils.crc import CRC

LAST = 0xFFFF
# Commands the test corrupts on purpose: their CRC must fail here.
CORRUPT = 0xBAD


def main(domain, iface, seconds):
    if os.environ.get("CYCLONEDDS_URI"):
        channel.ChannelConfigHasInterface = os.environ["CYCLONEDDS_URI"]
    ChannelFactoryInitialize(domain, iface)
    crc = CRC()
    seen = {"arm_sdk": 0, "crc_ok": 0, "crc_bad": 0, "corrupt_rejected": 0, "corrupt_accepted": 0,
            "hand": 0, "weights": [], "mode_machine": [], "q15": [], "hand_modes": None}
    lock = threading.Lock()
    done = threading.Event()

    def on_cmd(msg: LowCmd_):
        ok = crc.Crc(msg) == msg.crc
        with lock:
            if msg.reserve[0] == CORRUPT:
                seen["corrupt_rejected" if not ok else "corrupt_accepted"] += 1
            else:
                seen["arm_sdk"] += 1
                seen["crc_ok" if ok else "crc_bad"] += 1
                seen["weights"].append(msg.motor_cmd[29].q)
                seen["mode_machine"].append(msg.mode_machine)
                seen["q15"].append(msg.motor_cmd[15].q)
        if msg.reserve[0] == LAST:
            done.set()

    def on_hand(msg: HandCmd_):
        with lock:
            seen["hand"] += 1
            seen["hand_modes"] = [m.mode for m in msg.motor_cmd]

    sub = ChannelSubscriber("rt/arm_sdk", LowCmd_)
    sub.Init(on_cmd, 64)
    hand = ChannelSubscriber("rt/dex3/left/cmd", HandCmd_)
    hand.Init(on_hand, 16)
    pub = ChannelPublisher("rt/lowstate", LowState_)
    pub.Init()
    print("ready", flush=True)

    state = unitree_hg_msg_dds__LowState_()
    state.mode_machine = 5
    for i, m in enumerate(state.motor_state):
        m.q = 0.01 * i
    deadline = time.monotonic() + seconds
    period = 1.0 / 500
    next_at = time.monotonic()
    while not done.is_set() and time.monotonic() < deadline:
        state.tick += 1
        state.crc = crc.Crc(state)
        pub.Write(state)
        next_at += period
        time.sleep(max(0.0, next_at - time.monotonic()))
    with lock:
        seen["finished"] = done.is_set()
        seen["lowstate_published"] = state.tick
        print(json.dumps(seen), flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]), sys.argv[2], float(sys.argv[3]))
