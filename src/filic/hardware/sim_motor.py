"""Simulated MIT-mode motors on a CAN bus, for testing the driver without hardware.

``SimMotor`` is one motor, no bus: it decodes frames the way the firmware does, applies the MIT law
``tau = clamp(kp (p_des - p) + kd (v_des - v) + t_ff, +-t_max)`` on a rigid rotor
``J dv/dt = tau - b v`` (semi-implicit Euler), and builds its reply. Simulated time advances ``dt_s`` per
command received (not with the wall clock), so runs are deterministic. Disabled (before ENTER or after EXIT)
it applies no torque but still answers.

``SimMotorBank`` runs several of them behind one python-can bus in a background thread and takes faults:
drop the next n replies of a motor, make a motor silent, or have it answer under a wrong id.
"""

from __future__ import annotations

import gc
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from types import TracebackType
from typing import Self

import can

from filic.hardware.mit_codec import MotorReply, Special, decode_command, encode_reply, parse_special
from filic.hardware.motor_spec import MotorSpec, motor_specs
from filic.robots.config import MotorConfig


@dataclass(frozen=True)
class SimMotorParams:
    """Rotor inertia J (kg m^2), viscous damping b (Nm s/rad), simulated s per command, Euler substeps."""

    inertia_kg_m2: float = 1.0
    damping_nm_s_per_rad: float = 0.0
    dt_s: float = 0.004
    substeps: int = 4


class SimMotor:
    """One simulated MIT motor: state p (rad), v (rad/s), applied torque tau (Nm)."""

    def __init__(self, spec: MotorSpec, params: SimMotorParams | None = None, p0_rad: float = 0.0) -> None:
        self.spec = spec
        self.params = params or SimMotorParams()
        self.p = float(p0_rad)
        self.v = 0.0
        self.tau = 0.0
        self.enabled = False
        self.commands = 0  # ordinary commands received

    def handle(self, data: bytes, reply_id: int | None = None) -> bytes:
        """Act on one 8-byte frame (special or command); return the reply's data bytes (see ``reply``)."""
        kind = parse_special(data)
        if kind is Special.ENTER:
            self.enabled = True
        elif kind is Special.EXIT:
            self.enabled = False
            self.tau = 0.0
        elif kind is Special.ZERO:
            self.p = 0.0
        elif kind is None:
            self.commands += 1
            self.step(data)
        return self.reply(reply_id)

    def step(self, data: bytes) -> None:
        """Advance dt_s under the command frame ``data`` (torque zero while disabled)."""
        cmd = decode_command(data, self.spec.range)
        par = self.params
        h = par.dt_s / par.substeps
        t_max = self.spec.range.t_max
        for _ in range(par.substeps):
            law = cmd.kp * (cmd.p_des - self.p) + cmd.kd * (cmd.v_des - self.v) + cmd.t_ff
            self.tau = min(max(law, -t_max), t_max) if self.enabled else 0.0
            self.v += h * (self.tau - par.damping_nm_s_per_rad * self.v) / par.inertia_kg_m2
            self.p += h * self.v

    def reply(self, motor_id: int | None = None) -> bytes:
        """The reply frame of the present state (under ``motor_id`` if given: a misconfigured motor)."""
        reply = MotorReply(
            motor_id=self.spec.motor_id if motor_id is None else motor_id,
            p=self.p,
            v=self.v,
            effort=self.spec.torque_to_effort(self.tau),
            state=1 if self.enabled else 0,
            t_mos_c=30,
            t_rotor_c=30,
        )
        return encode_reply(reply, self.spec.range, self.spec.reply_format)


class BusResponder:
    """A background thread that answers frames on one python-can bus (the simulated motors' side of it).

    Subclasses implement ``_run`` (loop until ``_stop`` is set, receiving on ``_bus``). Use as a context manager,
    or call start() and stop()."""

    def __init__(self, channel: str, interface: str, name: str) -> None:
        self.channel, self.interface = channel, interface
        self._stop = threading.Event()
        self._bus = can.Bus(channel=channel, interface=interface)
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> Self:
        # Free pending cyclic garbage here, not on the bank's thread: a collection there can meet a mujoco
        # Renderer whose GL context belongs to this thread, and finalising it from the bank fails
        # (EGL_BAD_ACCESS) after stalling the replies for 0.1-0.7 s, far past a reply timeout.
        gc.collect()
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
        self._bus.shutdown()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()

    def _run(self) -> None:
        raise NotImplementedError


class SimMotorBank(BusResponder):
    """Simulated motors for every id of a motor config, answering on ``channel`` from a background thread.

    Replies go out with arbitration id ``master_id``. ``reply_ids`` maps a motor id to the id it wrongly
    names in its replies. Use as a context manager, or call start() and stop().
    """

    def __init__(
        self,
        motors: MotorConfig,
        channel: str,
        interface: str = "virtual",
        *,
        params: SimMotorParams | None = None,
        p0_rad: Mapping[int, float] | None = None,
        master_id: int = 0,
        reply_ids: Mapping[int, int] | None = None,
    ) -> None:
        self.motors = {
            s.motor_id: SimMotor(s, params, (p0_rad or {}).get(s.motor_id, 0.0)) for s in motor_specs(motors)
        }
        self.master_id = master_id
        self.reply_ids = dict(reply_ids or {})
        self._drop: dict[int, int] = {}
        self._silent: set[int] = set()
        self._lock = threading.Lock()
        super().__init__(channel, interface, "sim-motor-bank")

    def drop_replies(self, motor_id: int, count: int = 1) -> None:
        """Fault: the motor acts on its next ``count`` frames but sends no reply."""
        with self._lock:
            self._drop[motor_id] = self._drop.get(motor_id, 0) + count

    def set_silent(self, motor_id: int, silent: bool = True) -> None:
        """Fault: the motor ignores every frame and never answers (unpowered, unplugged, wrong id)."""
        with self._lock:
            (self._silent.add if silent else self._silent.discard)(motor_id)

    def state(self, motor_id: int) -> tuple[float, float, float]:
        """(p rad, v rad/s, tau Nm) of one motor, consistent under the bank's lock."""
        with self._lock:
            m = self.motors[motor_id]
            return m.p, m.v, m.tau

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self._bus.recv(timeout=0.005)
            if (
                msg is None
                or msg.is_error_frame
                or msg.arbitration_id not in self.motors
                or len(msg.data) != 8
            ):
                continue
            motor_id = msg.arbitration_id
            with self._lock:
                if motor_id in self._silent:
                    continue
                data = self.motors[motor_id].handle(bytes(msg.data), self.reply_ids.get(motor_id))
                if self._drop.get(motor_id, 0) > 0:
                    self._drop[motor_id] -= 1
                    continue
            self._bus.send(can.Message(arbitration_id=self.master_id, data=data, is_extended_id=False))
