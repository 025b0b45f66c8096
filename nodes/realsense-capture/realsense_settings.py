"""The RealSense node's settings, read from its environment (the dataflow YAML's `env:`)."""

from __future__ import annotations

from dataclasses import dataclass

from gaze2act_nodes import settings

from realsense_frames import COLOUR_FORMATS

#: What the node does when no (matching) RealSense is connected (env NO_DEVICE).
NO_DEVICE_CHOICES = ("wait", "exit")


@dataclass(frozen=True)
class Settings:
    #: Colour stream size and rate requested from the camera.
    width: int = 640
    height: int = 480
    fps: int = 30
    #: What the colour sensor is asked to deliver; `robot_image` is rgb8 whichever it is.
    fmt: str = "rgb8"
    #: Stream Z16 depth too and send it on `robot_depth`.
    depth: bool = False
    #: Depth stream size; aligned depth comes out at the colour size whatever this is.
    depth_width: int = 640
    depth_height: int = 480
    #: Reproject depth into the colour camera (rs.align), so pixel (u, v) is the same point
    #: in `robot_image` and `robot_depth`.
    align_depth: bool = True
    #: Serial number of the camera to open; None takes the first one found.
    serial: str | None = None
    #: `frame_id` of the colour frames (and of aligned depth).
    frame_id: str = "robot/head"
    #: Seconds between looks for a device that is not (yet) connected.
    retry_s: float = 3.0
    #: A stream that delivers nothing for this long is restarted (unplugged, USB reset).
    frame_timeout_ms: int = 2000
    #: `wait`: keep looking for the camera until the dataflow stops; `exit`: fail at once.
    no_device: str = "wait"

    @property
    def depth_frame_id(self) -> str:
        """Aligned depth is in the colour camera's frame; raw depth in the depth imager's."""
        return self.frame_id if self.align_depth else f"{self.frame_id}/depth"

    def describe(self) -> str:
        """The streams asked for, as a log line reads them."""
        wanted = f"colour {self.width}×{self.height} {self.fmt} @ {self.fps} fps"
        if self.depth:
            aligned = ", aligned to colour" if self.align_depth else ""
            wanted += f" + depth {self.depth_width}×{self.depth_height} z16{aligned}"
        return wanted

    @classmethod
    def from_env(cls) -> "Settings":
        """Reads every setting; raises settings.SettingError naming a bad one."""
        defaults = cls()
        width = settings.integer("WIDTH", defaults.width, minimum=1)
        height = settings.integer("HEIGHT", defaults.height, minimum=1)
        fmt = settings.choice("FORMAT", defaults.fmt, COLOUR_FORMATS)
        if fmt == "yuyv" and width % 2:
            raise settings.SettingError(
                f"env WIDTH={width} is odd, but FORMAT=yuyv packs pixels in pairs: "
                "use an even width"
            )
        return cls(
            width=width,
            height=height,
            fps=settings.integer("FPS", defaults.fps, minimum=1),
            fmt=fmt,
            depth=settings.flag("DEPTH", defaults.depth),
            depth_width=settings.integer("DEPTH_WIDTH", width, minimum=1),
            depth_height=settings.integer("DEPTH_HEIGHT", height, minimum=1),
            align_depth=settings.flag("ALIGN_DEPTH", defaults.align_depth),
            serial=settings.text("SERIAL"),
            frame_id=settings.text("FRAME_ID", defaults.frame_id),
            retry_s=settings.number("RETRY_S", defaults.retry_s, minimum=0.1),
            frame_timeout_ms=settings.integer(
                "FRAME_TIMEOUT_MS", defaults.frame_timeout_ms, minimum=100
            ),
            no_device=settings.choice("NO_DEVICE", defaults.no_device, NO_DEVICE_CHOICES),
        )
