"""Camera rendering in a separate process, so it never holds the physics' interpreter lock.

:class:`ProcessRenderer` starts a worker process (``spawn``) that builds the same station
model (same config: camera, wall and target poses are computed from it), renders frames for
the qpos it is sent, and hands them back through shared memory. The 1 kHz loop only pickles a
qpos and later copies one frame out of shared memory.

    renderer = ProcessRenderer(station_config_dict)
    job = renderer.submit(station.render_qpos())   # returns at once
    ...
    frame = job.result(timeout=5.0)                # (480, 640, 3) uint8, a copy

``station`` says which station the worker builds (:data:`STATIONS`): ``"constrained"`` (the
default: :class:`~visforce_sim.station.Station` from a ``StationConfig`` dict, camera
``overhead``) or ``"eyeinhand"`` (:class:`~visforce_sim.eyeinhand.EyeInHandStation` from an
``EyeInHandConfig`` dict, camera ``wrist``):

    renderer = ProcessRenderer(eyeinhand_config_dict, station="eyeinhand")

Rendering in a thread of the same process also works (``CameraRenderer``), but the physics
then loses the interpreter for parts of every frame: measured p99 step lateness 3.6 ms
in realtime mode with a thread, against the process here (see ``sim_bench``).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import select
import signal
import threading
import time
from multiprocessing import shared_memory
from typing import Any

import numpy as np

SLOTS = 4  # frames that may be in flight at once


def _die_with_parent() -> None:
    """Linux: SIGKILL this process when its parent dies, so a killed sim leaves no renderer."""
    with contextlib.suppress(Exception):
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


#: the stations a worker can build
STATIONS = ("constrained", "eyeinhand")


def _build(kind: str, cfg: dict) -> Any:
    """The station of ``kind`` from its config dict, and a renderer of its camera."""
    if kind == "constrained":
        from visforce_sim.station import CameraRenderer, Station, StationConfig

        station = Station(StationConfig.from_dict(cfg))
        return station, CameraRenderer
    if kind == "eyeinhand":
        from visforce_sim.camera import CameraRenderer
        from visforce_sim.eyeinhand import CAMERA_NAME, EyeInHandConfig, EyeInHandStation

        station = EyeInHandStation(EyeInHandConfig.from_dict(cfg))

        def renderer(st: Any, width: int, height: int) -> Any:
            return CameraRenderer(st, width=width, height=height, camera=CAMERA_NAME)

        return station, renderer
    raise ValueError(f"render: unknown station {kind!r}; choose from {', '.join(STATIONS)}")


def _worker(
    conn: Any, shm_name: str, cfg: dict, shape: tuple[int, int, int], kind: str = "constrained"
) -> None:
    _die_with_parent()
    # Ctrl-C reaches the whole process group; the sim decides when rendering ends (it sends
    # None at close), so a stop request must not kill frames the sim still renders
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.setdefault("MUJOCO_GL", "egl")
    # Mesa's llvmpipe would render on every core at once, 30 times a second, preempting the
    # 1 kHz loop on a small machine; one rasteriser thread leaves the other cores free.
    os.environ.setdefault("LP_NUM_THREADS", "1")
    shm = shared_memory.SharedMemory(name=shm_name)
    frames = None
    try:
        frames = np.ndarray((SLOTS, *shape), np.uint8, buffer=shm.buf)
        try:
            station, make_renderer = _build(kind, cfg)
            renderer = make_renderer(station, width=shape[1], height=shape[0])
        except Exception as exc:  # a bad config: tell the parent instead of dying silently
            conn.send(("error", None, f"{type(exc).__name__}: {exc}"))
            return
        renderer.render(station.render_qpos())  # GL context and first frame: ~0.2 s, now
        conn.send(("ready", None, None))
        while True:
            msg = conn.recv()
            if msg is None:
                break
            job, slot, qpos = msg
            try:
                frames[slot] = renderer.render(qpos)
                conn.send(("done", job, None))
            except Exception as exc:  # report, keep serving
                conn.send(("error", job, f"{type(exc).__name__}: {exc}"))
    except (EOFError, KeyboardInterrupt):
        pass
    finally:
        del frames
        shm.close()


class RenderJob:
    def __init__(self, owner: ProcessRenderer, job: int, slot: int) -> None:
        self._owner, self.job, self.slot = owner, job, slot
        self._frame: np.ndarray | None = None

    def done(self) -> bool:
        return self._frame is not None or self._owner._poll(self.job, 0.0)

    def result(self, timeout: float | None = None) -> np.ndarray:
        """The rendered frame (a copy), waiting up to ``timeout`` s; raises on failure."""
        if self._frame is None:
            try:
                done = self._owner._poll(self.job, timeout)
            except RuntimeError:  # the render process is gone: the job is, too
                self._owner._discard(self.job)
                raise
            if not done:
                raise TimeoutError(f"render job {self.job} not done within {timeout} s")
            self._frame = self._owner._collect(self)  # frees the slot
        return self._frame


class ProcessRenderer:
    """Renders a station's camera in a worker process (see the module doc).

    Args:
        station_config: the station's config as a dict (``to_dict()`` or ROS parameters).
        width, height: [px] frame size.
        station: which station the worker builds, one of :data:`STATIONS` (default
            ``"constrained"``, the Dean-Leon station; ``"eyeinhand"``: the TX90).

    Raises:
        ValueError: an unknown ``station``.
        RuntimeError: the worker did not start (its error, e.g. a bad config, is included).
    """

    def __init__(
        self,
        station_config: dict,
        width: int = 640,
        height: int = 480,
        station: str = "constrained",
    ) -> None:
        if station not in STATIONS:
            raise ValueError(f"render: unknown station {station!r}; choose from {STATIONS}")
        self.station = station
        self.shape = (height, width, 3)
        size = SLOTS * height * width * 3
        self._shm = shared_memory.SharedMemory(create=True, size=size)
        self._frames = np.ndarray((SLOTS, *self.shape), np.uint8, buffer=self._shm.buf)
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(
            target=_worker,
            args=(child, self._shm.name, station_config, self.shape, station),
            daemon=True,
            name="visforce-render",
        )
        self._proc.start()
        child.close()
        self._lock = threading.Lock()
        # Connection.poll(0) builds a selector per call: a standing poll object answers
        # "anything to read?" far cheaper, and the realtime sim asks every step
        self._ready = select.poll()
        self._ready.register(self._conn.fileno(), select.POLLIN)
        self._next_job = 0
        self._status: dict[int, str | None] = {}  # job -> None (pending) | "" (ok) | error
        if not self._conn.poll(60.0):
            self.close()
            raise RuntimeError("render process did not start within 60 s")
        try:
            status, _, err = self._conn.recv()
        except EOFError:
            status, err = "error", "it exited"
        if status != "ready":
            self.close()
            raise RuntimeError(f"render process failed to start: {err}")

    @property
    def pid(self) -> int | None:
        """The renderer process's pid (e.g. to give it a scheduling priority)."""
        return self._proc.pid

    def in_flight(self) -> int:
        """Frames submitted and not yet collected."""
        with self._lock:
            return len(self._status)

    def submit(self, qpos: np.ndarray) -> RenderJob:
        """Queue a frame. Raises RuntimeError when SLOTS frames are in flight: the caller
        drops the frame (realtime) or waits for the oldest one first (lockstep)."""
        with self._lock:
            if len(self._status) >= SLOTS:
                raise RuntimeError(f"render: {SLOTS} frames already in flight")
            job, self._next_job = self._next_job, self._next_job + 1
            slot = job % SLOTS
            try:
                self._conn.send((job, slot, np.asarray(qpos, float)))
            except (OSError, EOFError) as exc:  # the render process is gone
                raise RuntimeError(f"render process gone ({exc})") from None
            self._status[job] = None
        return RenderJob(self, job, slot)

    def _poll(self, job: int, timeout: float | None) -> bool:
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._lock:
            while self._status.get(job) is None:
                left = None if deadline is None else max(0.0, deadline - time.monotonic())
                try:
                    if left == 0.0:
                        if not self._ready.poll(0):
                            return False
                    elif not self._conn.poll(left):
                        return False
                    kind, done_job, err = self._conn.recv()
                except (OSError, EOFError) as exc:  # the render process is gone
                    raise RuntimeError(f"render process gone ({exc})") from None
                self._status[done_job] = "" if kind == "done" else (err or "render failed")
            return True

    def _discard(self, job: int) -> None:
        with self._lock:
            self._status.pop(job, None)

    def _collect(self, job: RenderJob) -> np.ndarray:
        with self._lock:
            err = self._status.pop(job.job)
            if err:
                raise RuntimeError(err)
            return self._frames[job.slot].copy()

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._conn.send(None)
        self._proc.join(timeout=2.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=2.0)
        with contextlib.suppress(Exception):
            del self._frames
            self._shm.close()
            self._shm.unlink()

    def __del__(self) -> None:  # pragma: no cover - best effort
        with contextlib.suppress(Exception):
            self.close()
