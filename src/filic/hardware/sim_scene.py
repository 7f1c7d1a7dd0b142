"""``--sim`` for the hardware commands that need a scene: the peg-in-hole plant behind MIT motors on a virtual CAN
bus (``filic.sim.motor_bus.PlantMotorBank``), rendered and judged from copies of its state while it runs on."""

from __future__ import annotations

from contextlib import ExitStack
from typing import Any

import numpy as np

from filic.hardware.bringup import sim_channel


class SimScene:
    """The environment ``config`` describes with the task drawn from ``seed``; its plant answers on ``bank``."""

    def __init__(self, config: Any, seed: int, stack: ExitStack) -> None:
        import mujoco

        from filic.sim.env import PegInHoleEnv
        from filic.sim.motor_bus import PlantMotorBank

        self.env = PegInHoleEnv(config)
        stack.callback(self.env.close)
        self.hole_xy = self.env.reset_task(seed)
        self.bank = stack.enter_context(PlantMotorBank(self.env.plant, sim_channel()))
        self.data = mujoco.MjData(self.env.plant.model)
        self.loop_config = self.env.loop_config()

    def observe(self, render: bool = True) -> tuple[dict[str, np.ndarray], bool, np.ndarray]:
        """The rendered frames (none where the environment renders nothing or ``render`` is False), whether the peg
        is in, and the true wrench (N, Nm, world, robot on environment)."""
        self.bank.snapshot(self.data)
        frames = ({} if self.env.cameras is None or not render else
                  {f"observation.images.{k}": v for k, v in self.env.cameras.render(self.data).items()})
        tcp = self.data.site_xpos[self.env.plant.tcp_site]
        return frames, self.env.task.success(tcp), self.bank.true_wrench()
