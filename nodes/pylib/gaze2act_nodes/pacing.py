"""Replay pacing and clocks for nodes that replay recorded sensor data."""

from __future__ import annotations

import time


class Pacer:
    """Sends recorded samples at their recorded rhythm, scaled by `speed` (0 = as fast as possible).

    Sample *i* is due at `start + (t_i − t_0) / speed`, like the Rust replayer, so a slow send does
    not shift every later sample.
    """

    def __init__(self, speed: float):
        self.speed = speed
        self._origin: tuple[int, float] | None = None

    def wait(self, t_ns: int) -> None:
        if self.speed <= 0:
            return
        if self._origin is None:
            self._origin = (t_ns, time.monotonic())
            return
        t0_ns, start = self._origin
        due = start + (t_ns - t0_ns) / 1e9 / self.speed
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)


class Rebase:
    """Maps a device clock onto the host's UNIX clock by the offset seen at the first sample.

    Live captures and "as live" replays stamp on the host clock, which the voice trigger and the
    robot camera use too; the offset is constant, so samples aligned on the device clock stay
    aligned.
    """

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self._offset_ns: int | None = None

    def __call__(self, device_ns: int) -> int:
        if not self.enabled:
            return int(device_ns)
        if self._offset_ns is None:
            self._offset_ns = time.time_ns() - int(device_ns)
        return int(device_ns) + self._offset_ns

    def reset(self) -> None:
        """Takes a new offset at the next sample (a replay that starts over)."""
        self._offset_ns = None
