"""Shared rig for hardware tests: simulated motors and the driver on a private python-can virtual channel."""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import can
import pytest

from filic.hardware.bus import MotorBus
from filic.hardware.robot import HardwareRobot
from filic.hardware.sim_motor import SimMotorBank, SimMotorParams
from filic.robots.config import RobotConfig

# Reply and enable timeouts on the virtual bus; only a lost reply waits this long. The simulated motors are a
# Python thread: a full garbage collection there (about 70 ms with torch and mujoco loaded) must not lose a reply.
TIMEOUT_S = 0.5


@pytest.fixture
def airbot() -> RobotConfig:
    return RobotConfig.load("airbot_play")


@pytest.fixture
def channel() -> str:
    return f"filic-hw-{uuid.uuid4().hex}"


@dataclass
class Rig:
    bank: SimMotorBank
    bus: MotorBus
    robot: HardwareRobot
    listener: can.BusABC  # sees every frame the driver sends

    def sent(self) -> list[can.Message]:
        """Frames the driver put on the bus since the last call."""
        frames = []
        while (msg := self.listener.recv(timeout=0.01)) is not None:
            if msg.arbitration_id != 0:  # replies go to master id 0
                frames.append(msg)
        return frames


@pytest.fixture
def make_rig(airbot: RobotConfig, channel: str) -> Iterator[Callable[..., Rig]]:
    """Factory: make_rig(config=None, bank_motors=None, **bank_options) -> Rig on this test's channel."""
    made: list[Rig] = []

    def make(config: RobotConfig | None = None, bank_motors: Any = None, **bank_options: Any) -> Rig:
        cfg = config or airbot
        assert cfg.motors is not None
        bank_options.setdefault("params", SimMotorParams(inertia_kg_m2=0.01))
        bank = SimMotorBank(bank_motors or cfg.motors, channel, **bank_options).start()
        bus = MotorBus(cfg.motors, channel, "virtual", reply_timeout_s=TIMEOUT_S, enable_timeout_s=TIMEOUT_S)
        listener = can.Bus(channel=channel, interface="virtual")
        rig = Rig(bank, bus, HardwareRobot(cfg, bus), listener)
        made.append(rig)
        return rig

    yield make
    for rig in made:
        rig.bus.close()
        rig.listener.shutdown()
        rig.bank.stop()


@pytest.fixture
def plant_banks(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """Every ``PlantMotorBank`` a command starts during the test, in order (to check its motors afterwards)."""
    from filic.sim import motor_bus

    banks: list[motor_bus.PlantMotorBank] = []

    class Recorded(motor_bus.PlantMotorBank):
        def start(self) -> motor_bus.PlantMotorBank:
            banks.append(self)
            return super().start()

    monkeypatch.setattr(motor_bus, "PlantMotorBank", Recorded)
    return banks

