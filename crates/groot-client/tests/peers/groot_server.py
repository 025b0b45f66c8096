"""A GR00T policy-server stand-in on the real stack the server uses: pyzmq (libzmq) REP,
msgpack, numpy arrays as {"__ndarray_class__": True, "as_npy": np.save bytes}.

Written here from the protocol (not GR00T's code), so that the Rust client is checked against
libzmq and numpy's own .npy reader/writer, not only against itself. Its "policy" answers every
G1 group's state plus RAMP per step, for HORIZON steps.

    python3 groot_server.py PORT     # prints "ready" once bound; serves until killed
"""

import io
import sys

import msgpack
import numpy as np
import zmq

HORIZON = 16
RAMP = 0.01
GROUPS = ["left_arm", "right_arm", "left_hand", "right_hand"]


def decode(obj):
    if "__ndarray_class__" in obj:
        return np.load(io.BytesIO(obj["as_npy"]), allow_pickle=False)
    return obj


def encode(obj):
    if isinstance(obj, np.ndarray):
        out = io.BytesIO()
        np.save(out, obj, allow_pickle=False)
        return {"__ndarray_class__": True, "as_npy": out.getvalue()}
    return obj


def get_action(obs):
    video = obs["video.rs_view"]
    assert video.dtype == np.uint8 and video.ndim == 4 and video.shape[0] == 1, video.shape
    task = obs["annotation.human.task_description"]
    assert isinstance(task, list) and len(task) == 1 and isinstance(task[0], str), task
    reply = {}
    for group in GROUPS:
        state = obs[f"state.{group}"]
        assert state.shape == (1, 7), (group, state.shape)
        steps = np.arange(HORIZON, dtype=np.float32)[:, None] * RAMP
        reply[f"action.{group}"] = (state.astype(np.float32) + steps).astype(np.float32)
    # The frame's mean colour, so the client can check the image arrived intact.
    reply["video_mean"] = np.array([video.mean()], dtype=np.float64)
    return reply


def main():
    socket = zmq.Context().socket(zmq.REP)
    socket.bind(f"tcp://127.0.0.1:{int(sys.argv[1])}")
    print("ready", flush=True)
    while True:
        request = msgpack.unpackb(socket.recv(), object_hook=decode)
        try:
            endpoint = request.get("endpoint", "get_action")
            if endpoint == "ping":
                result = {"status": "ok", "message": "Server is running"}
            elif endpoint == "get_action":
                result = get_action(request["data"])
            else:
                raise ValueError(f"Unknown endpoint: {endpoint}")
        except Exception as e:  # the server answers every failure as {"error": ...}
            result = {"error": f"{type(e).__name__}: {e}"}
        socket.send(msgpack.packb(result, default=encode))


if __name__ == "__main__":
    main()
