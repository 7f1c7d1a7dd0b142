"""The simulated arm behind MIT-mode motors on a CAN bus: the hardware path without hardware.

``PlantMotorBank`` answers every motor id of a robot config on a python-can channel (``virtual`` by default) as
MIT firmware does: ENTER / EXIT / ZERO special frames, command frames decoded with each motor's ranges (so the
commands are quantised as on the wire), replies with position, velocity and effort (the motor's current reading of
the plant's measured torque) encoded the same way. Behind them is a ``filic.sim.plant.Plant``: a round is one
command frame to every motor, after which the plant runs that MIT command for ``steps_per_round`` physics steps
(8 at 2 kHz: one 250 Hz host tick) and every motor replies. Simulated time advances per round, not with the wall
clock, so a slow host sees a slow world rather than a fast one. A motor out of motor mode applies no torque (the
arm falls under gravity, as an unbraked one does).

``push(force_n, t_from_s, t_to_s)`` applies a force at the TCP (N, world, on the robot: a hand pushing the tool)
during that window of simulated time; ``true_wrench()`` is the plant's ground truth (the robot on its environment,
so a push down reads f_z > 0, as a hanging mass does).
"""

from __future__ import annotations

import threading

import can
import mujoco
import numpy as np

from filic.errors import FilicError
from filic.hardware.mit_codec import MotorReply, Special, decode_command, encode_reply, parse_special
from filic.hardware.motor_spec import motor_specs
from filic.hardware.sim_motor import BusResponder
from filic.robots.config import TOOL_BODY
from filic.robots.interface import MitCommand
from filic.sim.plant import Plant


class PlantMotorBank(BusResponder):
    """A Plant's joints as MIT motors on ``channel`` (one per motor id of the plant's robot config)."""

    def __init__(self, plant: Plant, channel: str, interface: str = "virtual", *, steps_per_round: int = 8,
                 master_id: int = 0) -> None:
        motors = plant.robot.motors
        if motors is None:
            raise FilicError(f"robot {plant.robot.name!r} has no [motors] section: no motor ids to answer as")
        if steps_per_round < 1:
            raise FilicError(f"steps_per_round must be at least 1, got {steps_per_round}")
        self.plant = plant
        self.specs = motor_specs(motors)
        self._index = {s.motor_id: i for i, s in enumerate(self.specs)}
        n = len(self.specs)
        self.enabled = np.zeros(n, dtype=bool)
        self._frames: list[bytes | None] = [None] * n
        self.steps_per_round = steps_per_round
        self.master_id = master_id
        self.rounds = 0
        self._push: tuple[np.ndarray, float, float] | None = None
        self._tool = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_BODY, TOOL_BODY)
        self._lock = threading.Lock()
        super().__init__(channel, interface, "plant-motor-bank")

    @property
    def sim_time_s(self) -> float:
        """Simulated seconds the plant has run."""
        with self._lock:
            return self.plant.time

    def push(self, force_n: np.ndarray | list[float], t_from_s: float, t_to_s: float) -> None:
        """Apply ``force_n`` (N, world, on the robot) at the TCP while the plant's time is in [t_from_s, t_to_s)."""
        force = np.asarray(force_n, dtype=float)
        if force.shape != (3,) or not np.all(np.isfinite(force)):
            raise FilicError(f"a push is a finite 3-vector in N, got {force_n!r}")
        if self._tool < 0:
            raise FilicError(f"a push needs the robot's tool body {TOOL_BODY!r}; this model has none")
        with self._lock:
            self._push = (force, float(t_from_s), float(t_to_s))

    def true_wrench(self) -> np.ndarray:
        """The plant's true wrench now (6,; N and Nm about the TCP, world frame, robot on environment)."""
        with self._lock:
            return self.plant.true_wrench()

    def snapshot(self, data: mujoco.MjData) -> None:
        """Copy the plant's present state into ``data`` (an MjData of the plant's model): render or judge it there,
        outside the bank's lock, while the plant runs on."""
        with self._lock:
            mujoco.mj_copyData(data, self.plant.model, self.plant.data)

    # -- the bank's thread -----------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self._bus.recv(timeout=0.005)
            if msg is None or msg.is_error_frame or msg.arbitration_id not in self._index or len(msg.data) != 8:
                continue
            i = self._index[msg.arbitration_id]
            data = bytes(msg.data)
            kind = parse_special(data)
            with self._lock:
                if kind is not None:
                    self._special(i, kind)
                    self._reply([i])
                    continue
                self._frames[i] = data
                if all(f is not None for f in self._frames):
                    self._round()
                    self._reply(range(len(self.specs)))

    def _special(self, i: int, kind: Special) -> None:
        if kind is Special.ENTER:
            if not self.enabled.any():
                self.plant.enable()
            self.enabled[i] = True
            self._frames[i] = None
        elif kind is Special.EXIT:
            self.enabled[i] = False
            if not self.enabled.any():
                self.plant.disable()
        # Special.ZERO (set the encoder's zero) is not simulated: the plant's joint zero is its model's

    def _round(self) -> None:
        """Every motor has its command: run them for one round, forget them."""
        frames = [decode_command(f, s.range) for f, s in zip(self._frames, self.specs, strict=True) if f is not None]
        on = self.enabled.astype(float)
        cmd = MitCommand(q_des=np.array([f.p_des for f in frames]), v_des=np.array([f.v_des for f in frames]),
                         kp=on * [f.kp for f in frames], kd=on * [f.kd for f in frames],
                         tau_ff=on * np.clip([f.t_ff for f in frames], [-s.range.t_max for s in self.specs],
                                             [s.range.t_max for s in self.specs]))
        if self.enabled.any():
            self.plant.send(cmd)
        self._apply_push()
        self.plant.step(self.steps_per_round)
        self._frames = [None] * len(self.specs)
        self.rounds += 1

    def _apply_push(self) -> None:
        d = self.plant.data
        if self._tool < 0:
            return
        d.xfrc_applied[self._tool] = 0.0
        if self._push is None:
            return
        force, t0, t1 = self._push
        if t0 <= d.time < t1:  # the force at the TCP: at the body's centre of mass plus its moment
            tcp = d.site_xpos[self.plant.tcp_site]
            d.xfrc_applied[self._tool, :3] = force
            d.xfrc_applied[self._tool, 3:] = np.cross(tcp - d.xipos[self._tool], force)

    def _reply(self, which: range | list[int]) -> None:
        state = self.plant.read()
        for i in which:
            spec = self.specs[i]
            reply = MotorReply(motor_id=spec.motor_id, p=float(state.q[i]), v=float(state.v[i]),
                               effort=spec.torque_to_effort(float(state.tau[i])) if self.enabled[i] else 0.0,
                               state=1 if self.enabled[i] else 0, t_mos_c=30, t_rotor_c=30)
            data = encode_reply(reply, spec.range, spec.reply_format)
            self._bus.send(can.Message(arbitration_id=self.master_id, data=data, is_extended_id=False))
