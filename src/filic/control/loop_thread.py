"""The inner loop in its own thread, so that the host ticks go on while the policy thinks.

``ControlLoop.step_outer`` runs the host ticks inside the caller: on a wall clock, nothing drives the motors while
the caller does anything else (a forward pass of the policy, 30+ ms with the ``paper`` preset; a camera read). On
hardware the outer loop therefore runs the policy in the main thread and ``LoopThread`` runs the host ticks, 250 Hz
on the wall clock, in a thread of their own:

- ``start()`` enables the motors and tares (in the calling thread), then starts the ticks;
- ``submit(target)`` hands the newest target to the loop (it plans on its next outer-tick boundary, as
  ``ControlLoop.submit_target`` says); ``observe()`` is the loop's observation now. Both take the loop's lock, which
  the tick holds over its work and releases while it waits for its deadline;
- an exception inside a tick (a lost motor, a driver error) has already disabled the motors
  (``ControlLoop.host_tick``); ``submit`` and ``observe`` then raise ``FilicError`` naming it;
- ``close()`` (also the context manager's exit) stops the ticks, then disables the motors.

Torch and onnxruntime release the GIL inside their kernels, so a forward pass in the main thread leaves the ticks
running. Pure-Python work in the main thread does not: the interpreter switches threads every
``sys.getswitchinterval()`` seconds (5 ms by default, more than a 4 ms tick), so ``start`` lowers it to
``switch_interval_s`` (0.5 ms) for the thread's life and restores it at ``close``.
"""

from __future__ import annotations

import sys
import threading
from typing import Any

import numpy as np

from filic.control.runtime import ControlLoop, Observation
from filic.control.targets import CartesianTarget
from filic.errors import FilicError


class LoopThread:
    """Host ticks of ``loop`` in a daemon thread on the wall clock; targets in and observations out, thread-safe."""

    def __init__(self, loop: ControlLoop, switch_interval_s: float = 5e-4) -> None:
        if loop.mode != "wall":
            raise FilicError("a loop thread needs the wall clock (a simulated robot under the sim clock is stepped "
                             "by its caller: use step_outer)")
        if not switch_interval_s > 0:
            raise FilicError(f"the switch interval must be positive, got {switch_interval_s:g} s")
        self.loop = loop
        self.lock = threading.Lock()
        self.switch_interval_s = switch_interval_s
        self._previous_interval: float | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    def start(self) -> Observation:
        """Enable, hold and tare (``ControlLoop.start``), then run the ticks in the background; the first obs."""
        if self._thread is not None:
            raise FilicError("the loop thread is already running")
        obs = self.loop.start()
        self._previous_interval = sys.getswitchinterval()
        sys.setswitchinterval(self.switch_interval_s)
        self._thread = threading.Thread(target=self._run, name="filic-host-loop", daemon=True)
        self._thread.start()
        return obs

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self.loop.host_tick(self.lock)
        except BaseException as exc:  # the tick has disabled the motors; the caller learns at its next call
            self.error = exc

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _check(self) -> None:
        if self.error is not None:
            raise FilicError(f"the control loop stopped: {type(self.error).__name__}: {self.error}") from self.error
        if self._thread is None:
            raise FilicError("the loop thread has not started (call start())")

    def submit(self, target: CartesianTarget | np.ndarray | list[float] | tuple[float, ...]) -> bool:
        """The newest outer-loop target (m, world); False if the safety layer rejected it (not finite)."""
        self._check()
        with self.lock:
            return self.loop.submit_target(target)

    def observe(self) -> Observation:
        """The loop's observation now (the last finished tick's reading, estimate and set-point)."""
        self._check()
        with self.lock:
            return self.loop.observation()

    def hold_rotation(self, rot: np.ndarray) -> None:
        """The tool orientation the IK holds for position-only targets from the next plan on (rotation matrix,
        world from TCP; ``IKSolver.hold_rotation``)."""
        self._check()
        with self.lock:
            self.loop.ik.hold_rotation(rot)

    def request_tare(self, ticks: int | None = None) -> None:
        """Tare the estimator again on the next host ticks' readings (``ControlLoop.request_tare``)."""
        self._check()
        with self.lock:
            self.loop.request_tare(ticks)

    @property
    def tare_pending(self) -> bool:
        """A requested tare not finished yet."""
        with self.lock:
            return self.loop.tare_pending

    def clear_hold(self) -> None:
        """Release a latched hold (a force stop): ``ControlLoop.clear_hold`` between two ticks."""
        self._check()
        with self.lock:
            self.loop.clear_hold()

    def close(self) -> None:
        """Stop the ticks (the one running finishes), then disable the motors. Safe to call twice."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        if self._previous_interval is not None:
            sys.setswitchinterval(self._previous_interval)
            self._previous_interval = None
        self.loop.release()

    def __enter__(self) -> LoopThread:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
