"""Live Project Aria streaming through Meta's client SDK (projectaria-client-sdk).

Gen2 computes eye gaze on the glasses and streams it (`sdk_gen2` + `aria.stream_receiver`).
Gen1 streams only eye-tracking camera images: its gaze must be inferred on the host with Meta's
eye-gaze model (projectaria_eyetracking, from GitHub; env ET_MODEL = its weights folder).

Samples arrive on the SDK's threads and are handed to the node's loop through a queue, so the
dora calls all stay on one thread.
"""

from __future__ import annotations

import queue
from pathlib import Path

from aria_data import AriaDataError, Frame, RawGaze, calibration_doc, gaze_from_eyegaze

NO_DEVICE_HINT = (
    "connect the glasses over USB (check `aria-doctor` / `aria_gen2 device list`), "
    "or replay a recording instead: set SOURCE=vrs and VRS=<file.vrs>"
)


class LiveSource:
    """A streaming device; `samples` is the queue of Frame / RawGaze, `calibration` a doc."""

    def __init__(self, device: str, serial: str | None, profile: str | None, interface: str,
                 et_model: str | None, queue_size: int = 256):
        self.device = device
        self.samples: queue.Queue = queue.Queue(maxsize=queue_size)
        self.calibration: dict | None = None
        self.dropped = 0
        self._stop = None
        if device == "gen2":
            self._start_gen2(serial, profile or "profile9", interface)
        elif device == "gen1":
            self._start_gen1(serial, profile or "profile18", interface, et_model)
        else:
            raise AriaDataError(f"DEVICE={device!r} must be gen1 or gen2")

    def _put(self, sample) -> None:
        try:
            self.samples.put_nowait(sample)
        except queue.Full:
            # The node fell behind: keep the stream live rather than queueing seconds of lag.
            self.dropped += 1

    def stop(self) -> None:
        if self._stop is not None:
            self._stop()
            self._stop = None

    # --- Gen2: on-device gaze ---------------------------------------------------------------
    def _start_gen2(self, serial, profile, interface) -> None:
        import aria.sdk_gen2 as sdk_gen2
        import aria.stream_receiver as receiver

        client = sdk_gen2.DeviceClient()
        config = sdk_gen2.DeviceClientConfig()
        if serial:
            config.device_serial = serial
        client.set_client_config(config)
        try:
            device = client.connect()
        except RuntimeError as e:
            raise AriaDataError(f"no Aria Gen2 glasses: {e}; {NO_DEVICE_HINT}") from None
        streaming = sdk_gen2.HttpStreamingConfig()
        streaming.profile_name = profile
        interfaces = {"usb": sdk_gen2.StreamingInterface.USB_NCM,
                      "wifi": sdk_gen2.StreamingInterface.WIFI_STA}
        streaming.streaming_interface = interfaces[interface]
        device.set_streaming_config(streaming)

        def on_calib(device_calib):
            self.calibration = calibration_doc(device_calib, "gen2")

        def on_rgb(image_data, record):
            self._put(Frame(image_data.to_numpy_array(), int(record.capture_timestamp_ns),
                            int(record.frame_number)))

        def on_gaze(eye_gaze):
            g = gaze_from_eyegaze(eye_gaze, "device")
            if g is not None:
                self._put(g)

        stream_receiver = receiver.StreamReceiver(enable_image_decoding=True)
        server = sdk_gen2.HttpServerConfig()
        server.address = "0.0.0.0"
        server.port = 6768
        stream_receiver.set_server_config(server)
        stream_receiver.register_device_calib_callback(on_calib)
        stream_receiver.register_rgb_callback(on_rgb)
        stream_receiver.register_eye_gaze_callback(on_gaze)
        stream_receiver.start_server()
        device.start_streaming()

        def stop():
            device.stop_streaming()
            stream_receiver.stop_server()

        self._stop = stop

    # --- Gen1: host-side gaze from the eye-tracking camera -----------------------------------
    def _start_gen1(self, serial, profile, interface, et_model) -> None:
        if not et_model:
            raise AriaDataError(
                "Gen1 glasses stream no eye gaze: live Gen1 gaze needs Meta's eye-gaze model on "
                "the host. Install projectaria_eyetracking (github.com/facebookresearch/"
                "projectaria_eyetracking) and set ET_MODEL to its weights folder (with "
                "weights.pth and config.yaml), or use Gen2 glasses, or replay a VRS with its MPS "
                "eye gaze CSV"
            )
        model = Path(et_model)
        weights, config = model / "weights.pth", model / "config.yaml"
        if not (weights.is_file() and config.is_file()):
            raise AriaDataError(f"ET_MODEL={et_model}: expected {weights} and {config}")
        try:
            from projectaria_eyetracking.inference.infer import EyeGazeInference
            import torch
        except ImportError as e:
            raise AriaDataError(
                f"ET_MODEL is set but projectaria_eyetracking cannot be imported ({e}); install "
                "it into the device nodes' Python folder"
            ) from None
        inference = EyeGazeInference(str(weights), str(config), "cpu")

        import aria.sdk as sdk
        from projectaria_tools.core import calibration as pat_calibration

        client = sdk.DeviceClient()
        config_ = sdk.DeviceClientConfig()
        if serial and "." in serial:
            config_.ip_v4_address = serial  # Gen1 over Wi-Fi is addressed by IP
        client.set_client_config(config_)
        try:
            device = client.connect()
        except RuntimeError as e:
            raise AriaDataError(f"no Aria Gen1 glasses: {e}; {NO_DEVICE_HINT}") from None
        manager = device.streaming_manager
        streaming = sdk.StreamingConfig()
        streaming.profile_name = profile
        if interface == "usb":
            streaming.streaming_interface = sdk.StreamingInterface.Usb
        streaming.security_options.use_ephemeral_certs = True
        manager.streaming_config = streaming
        manager.start_streaming()
        device_calib = pat_calibration.device_calibration_from_json_string(
            manager.sensors_calibration()
        )
        self.calibration = calibration_doc(device_calib, "gen1")

        source = self

        class Observer:
            def on_image_received(self, image, record):
                stamp = int(record.capture_timestamp_ns)
                if record.camera_id == sdk.CameraId.Rgb:
                    source._put(Frame(image, stamp, int(record.frame_number)))
                elif record.camera_id == sdk.CameraId.EyeTrack:
                    preds, _, _ = inference.predict(torch.tensor(image, dtype=torch.float32))
                    yaw, pitch = (float(v) for v in preds[0][:2])
                    source._put(RawGaze(yaw, pitch, None, stamp, "host-model"))

        streaming_client = manager.streaming_client
        sub = streaming_client.subscription_config
        sub.subscriber_data_type = sdk.StreamingDataType.Rgb | sdk.StreamingDataType.EyeTrack
        options = sdk.StreamingSecurityOptions()
        options.use_ephemeral_certs = True
        sub.security_options = options
        streaming_client.subscription_config = sub
        observer = Observer()
        streaming_client.set_streaming_client_observer(observer)
        streaming_client.subscribe()

        def stop():
            streaming_client.unsubscribe()
            manager.stop_streaming()

        self._stop = stop
