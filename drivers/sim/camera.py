"""A simulated camera implementing :class:`drivers.protocols.Camera`: it renders the board where
it truly is at each frame's time.

Virtual clock: after :meth:`SimCamera.open`, frame ``k`` starts its exposure at
``t_k = t_origin + k / fps`` (monotonic seconds; that is ``Frame.timestamp``) and becomes
available ``latency_s`` later (the readout). Frames are captured into ``buffers`` driver buffers
the way V4L2 does it: an available frame takes a free buffer, or is dropped when all buffers hold
frames nobody dequeued. So after a pause, the oldest buffered frame can be much older than the
pause's end: the stale-buffer trap of real cameras (shared/notes/v4l2.md: a frame 969 ms old after
1 s without reading).

- :meth:`SimCamera.grab_after` dequeues and discards buffered frames until one has
  ``t_k > t``, waiting for new ones as needed: the protocol's guarantee.
- :meth:`SimCamera.read_buffered` is the naive read (``cv2.VideoCapture.read``): the oldest
  buffered frame, however old. With ``stale_buffers=True`` ``grab_after`` behaves like that too
  (a deliberately broken camera, to test the capture engine's own timestamp check).

The frame clock is wall time: the arm's ``time_scale`` does not change ``fps``.

Rendering is lazy: only a frame that is returned is rendered (discarded ones cost nothing), at
the scene pose ``T_camera_board(t_k)``; rendering a 1280x720 frame takes ~0.15 s (the first one
~2 s, building the renderer's ray cache). Frames are (H, W) uint8 grey.

Faults: :meth:`SimCamera.drop_link` (no frames arrive; ``grab_after`` waits for the device to
come back and reopens it, or raises LinkLostError at its timeout), :meth:`SimCamera.restore_link`;
:meth:`SimCamera.unplug` (the device node is gone for a while, as when a USB cable is pulled:
``grab_after`` waits for it like the V4L2 adapter and, when it is not back by its timeout,
raises LinkLostError and leaves the camera closed; :meth:`SimCamera.open` raises DeviceError
until it is plugged back in), :meth:`SimCamera.replug`.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from armcal.core.errors import DeviceError, LinkLostError
from armcal.drivers.protocols import CameraReport, Frame
from armcal.drivers.sim.render import RenderedView, render_board
from armcal.drivers.sim.settings import SimCameraSettings
from armcal.solver import BoardSpec, Intrinsics

#: Polling period while the device is dropped, wall seconds.
POLL_S = 0.01


class SimCamera:
    """Simulated camera (see the module docstring).

    Args:
        settings: camera behaviour.
        board: the TRUE board (true square size) to render.
        intrinsics: the cell's true intrinsics (image size, K, distortion).
        T_camera_board_at: ``t -> (4, 4)`` true board pose in the camera frame at monotonic ``t``
            (built from the arm's true pose by :func:`drivers.sim.cell.build_sim_cell`).
        rng: image-noise source (seeded for reproducible frames).

    Test hooks: :attr:`last_view` (the RenderedView of the last returned frame, with its true
    corner pixels), :meth:`drop_link`, :meth:`restore_link`, :attr:`render_times_s`.
    """

    def __init__(self, settings: SimCameraSettings, board: BoardSpec, intrinsics: Intrinsics,
                 T_camera_board_at: Callable[[float], np.ndarray],
                 rng: np.random.Generator | None = None):
        self.settings = settings
        self.board = board
        self.intrinsics = intrinsics
        self._scene = T_camera_board_at
        self._rng = np.random.default_rng() if rng is None else rng
        self._lock = threading.RLock()
        self._open = False
        self._dropped = settings.fault == "dropped"
        self._drop_until: float | None = None
        self._unplugged_until: float | None = None  # the device node is gone until then
        self.opens: list[tuple[float, bool]] = []  # (monotonic time, succeeded) of each open()
        self._origin = 0.0
        self._next_k = 0
        self._seq_base = 0
        self._queue: deque[int] = deque()
        self.last_view: RenderedView | None = None
        self.render_times_s: list[float] = []

    # ---- virtual clock -------------------------------------------------------------------
    def _t(self, k: int) -> float:
        return self._origin + k / self.settings.fps

    def _restart_clock(self, now: float) -> None:
        self._seq_base += self._next_k
        self._origin = now + float(self._rng.uniform(0.0, 1.0 / self.settings.fps))
        self._next_k = 0
        self._queue.clear()

    def _advance(self, now: float) -> None:
        """Capture every frame available by ``now`` into a free buffer, or drop it."""
        readout = self.settings.readout_s
        while self._t(self._next_k) + readout <= now:
            if len(self._queue) < self.settings.buffers:
                self._queue.append(self._next_k)
                self._next_k += 1
            else:  # all buffers full: every frame available by now is dropped
                last = math.floor((now - readout - self._origin) * self.settings.fps)
                self._next_k = max(self._next_k, last + 1)

    def _render(self, k: int) -> Frame:
        t_k = self._t(k)
        T = np.asarray(self._scene(t_k), dtype=float)
        s = self.settings
        start = time.perf_counter()
        view = render_board(self.board, self.intrinsics, T, blur_sigma_px=s.blur_sigma_px,
                            noise_std=s.noise_std, exposure=s.exposure,
                            light_gradient=s.light_gradient, background=s.background,
                            supersample=s.supersample, rng=self._rng)
        self.render_times_s.append(time.perf_counter() - start)
        self.last_view = view
        return Frame(image=view.image, timestamp=t_k, sequence=self._seq_base + k)

    # ---- faults --------------------------------------------------------------------------
    def drop_link(self, for_s: float | None = None) -> None:
        """Unplug the camera: no frames arrive; it comes back after ``for_s`` wall seconds
        (None: only on :meth:`restore_link`)."""
        with self._lock:
            self._dropped = True
            self._drop_until = None if for_s is None else time.monotonic() + float(for_s)

    def restore_link(self) -> None:
        """Plug the camera back in (the next grab reopens it: a new clock, empty buffers)."""
        with self._lock:
            self._drop_until = time.monotonic()

    def unplug(self, for_s: float | None = None) -> None:
        """Pull the camera's cable: the device node disappears for ``for_s`` wall seconds (None:
        until :meth:`replug`). See the module docstring for what the calls do meanwhile."""
        with self._lock:
            until = math.inf if for_s is None else time.monotonic() + float(for_s)
            self._unplugged_until = until
            self._dropped = True
            self._drop_until = None if for_s is None else until

    def replug(self) -> None:
        """Plug the cable back in now."""
        with self._lock:
            now = time.monotonic()
            self._unplugged_until = now
            self._drop_until = now

    def unplugged(self, now: float | None = None) -> bool:
        """True while the device node is gone."""
        now = time.monotonic() if now is None else now
        return self._unplugged_until is not None and now < self._unplugged_until

    # ---- Camera protocol -----------------------------------------------------------------
    def open(self) -> CameraReport:
        """Start the virtual clock; report the settings (DeviceError when unplugged)."""
        with self._lock:
            if self.settings.fault == "unplugged":
                raise DeviceError("sim camera: device not found (simulated fault: unplugged)")
            if self.unplugged():
                self.opens.append((time.monotonic(), False))
                raise DeviceError("sim camera: device not found (unplugged)")
            self.opens.append((time.monotonic(), True))
            self._restart_clock(time.monotonic())
            self._open = True
            s, intr = self.settings, self.intrinsics
            values = {"driver": "sim", "width": intr.width, "height": intr.height, "fps": s.fps,
                      "fourcc": "GREY", "buffers": s.buffers, "exposure": s.exposure,
                      "blur_sigma_px": s.blur_sigma_px, "noise_std": s.noise_std}
            warnings = []
            if s.stale_buffers:
                warnings.append("stale_buffers is on: grab_after returns buffered frames "
                                "without flushing (a test mode)")
            return CameraReport(values=values, warnings=tuple(warnings))

    def close(self) -> None:
        """Stop the virtual clock. Safe to call twice."""
        with self._lock:
            self._open = False
            self._queue.clear()

    def grab_after(self, t_monotonic: float, *, timeout_s: float) -> Frame:
        """The first frame with ``timestamp > t_monotonic`` (older buffered frames discarded
        unrendered); LinkLostError when none is available within ``timeout_s`` wall seconds."""
        return self._read(float(t_monotonic), float(timeout_s),
                          naive=self.settings.stale_buffers)

    def read_buffered(self, *, timeout_s: float = 1.0) -> Frame:
        """Naive read: the oldest buffered frame, however old (what ``VideoCapture.read`` does)."""
        return self._read(-math.inf, float(timeout_s), naive=True)

    def _read(self, t_after: float, timeout_s: float, naive: bool) -> Frame:
        start = time.monotonic()
        deadline = start + timeout_s
        while True:
            with self._lock:
                if not self._open:
                    raise DeviceError("sim camera: not open (call open() first)")
                now = time.monotonic()
                if self._dropped and self._drop_until is not None and now >= self._drop_until:
                    self._dropped = False
                    self._drop_until = None
                    self._restart_clock(now)  # the reopen
                if self._dropped:
                    wake = now + POLL_S
                else:
                    self._advance(now)
                    while self._queue:
                        k = self._queue.popleft()
                        if naive or self._t(k) > t_after:
                            return self._render(k)
                    wake = self._t(self._next_k) + self.settings.readout_s
            if wake > deadline:
                time.sleep(max(deadline - time.monotonic(), 0.0))
                state = "the device dropped and did not come back" if self._dropped else (
                    "no newer frame arrived")
                with self._lock:
                    if self.unplugged():  # the device node is gone: nothing left open
                        self._open = False
                        state = "the device was unplugged and is not back"
                raise LinkLostError(f"sim camera: no frame after t={t_after:.3f} within "
                                    f"{timeout_s:g} s ({state})")
            time.sleep(max(wake - time.monotonic(), 0.0))
