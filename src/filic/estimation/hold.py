"""A joint-space hold for experiments: joint PD about a pose plus gravity feed-forward from the twin.

This is the stand-in inner loop of the estimator experiments: it runs at the host rate (250 Hz) and sends MIT
commands ``kp (q0 - q) + kd (0 - v) + g_twin(q)``. The twin knows nothing of payloads, so a load makes the arm
sag until the PD balances it, as on the real robot.
"""

from __future__ import annotations

import numpy as np

from filic.estimation.twin import DigitalTwin
from filic.robots.interface import MitCommand
from filic.sim.plant import Plant

HOST_RATE_HZ = 250


class JointHold:
    """Hold ``q0`` (rad) on a plant; ``tick()`` runs one host period (read, command, physics)."""

    def __init__(self, plant: Plant, twin: DigitalTwin, q0: np.ndarray, host_rate_hz: int = HOST_RATE_HZ):
        self.plant, self.twin = plant, twin
        self.q0 = np.asarray(q0, dtype=float)
        self.substeps = round(1.0 / (host_rate_hz * plant.timestep))
        gains = plant.robot.control
        self.kp, self.kd = gains.kp_nm_per_rad, gains.kd_nm_s_per_rad
        self.limit_nm = plant.robot.control.torque_limit_nm
        self.command: MitCommand | None = None
        self.torque_step = np.zeros(plant.n_joints)  # Nm: the motors' torque step at the last command
        plant.set_joint_state(self.q0)
        plant.enable()

    def tick(self, q_target: np.ndarray | None = None, v_target: np.ndarray | None = None) -> None:
        """One host period: read the arm, send the PD + gravity command, advance the physics."""
        state = self.plant.read()
        tau_ff = self.twin.gravity(state.q)
        q_des = self.q0 if q_target is None else q_target
        command = MitCommand.hold(q_des, self.kp, self.kd, tau_ff)
        if v_target is not None:
            command.v_des = np.asarray(v_target, dtype=float)
        self.torque_step = command.torque_step(self.command, state.q, state.v, self.limit_nm)
        self.plant.send(command)
        self.command = command
        self.plant.step(self.substeps)
