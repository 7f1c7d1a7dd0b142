"""Per-robot configuration: which MJCF, which joints, which TCP site, gains, limits and motor ranges.

A robot is data, not code: ``RobotConfig.load("airbot_play")`` reads ``robots/configs/airbot_play.toml``;
``RobotConfig.load(path)`` reads any TOML file of the same shape (paths inside it are relative to the file).
Every array has one entry per joint, in the order of ``joints``.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from filic.errors import FilicError

CONFIG_DIR = Path(__file__).parent / "configs"
TOOL_BODY = "tool"  # the robot files' body at the flange that carries the tool (and a payload, and the load tare)


@dataclass(frozen=True)
class ControlConfig:
    """Joint-impedance defaults and safety limits (units in the names)."""

    kp_nm_per_rad: np.ndarray
    kd_nm_s_per_rad: np.ndarray
    torque_limit_nm: np.ndarray
    velocity_limit_rad_s: np.ndarray
    joint_limit_margin_rad: float = 0.02
    max_target_step_rad: float = np.pi / 24
    watchdog_s: float = 0.25


@dataclass(frozen=True)
class MotorConfig:
    """MIT-mode motor bus settings: CAN ids and the ranges the 8-byte frames encode (symmetric, +-)."""

    ids: tuple[int, ...]
    models: tuple[str, ...]
    current_per_nm: np.ndarray
    p_range_rad: np.ndarray
    v_range_rad_s: np.ndarray
    t_range_nm: np.ndarray
    kp_max: float = 500.0
    kd_max: float = 5.0


@dataclass(frozen=True)
class RobotConfig:
    """Everything FILIC needs to know about one serial arm."""

    name: str
    mjcf: Path
    joints: tuple[str, ...]
    actuators: tuple[str, ...]
    tcp_site: str
    control: ControlConfig
    motors: MotorConfig | None = None
    ft_site: str | None = None
    flange_body: str | None = None
    tool_body: str | None = None
    home_q_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @staticmethod
    def load(name_or_path: str | Path) -> RobotConfig:
        """Load a robot by name (a file in ``robots/configs``) or by path to a TOML file."""
        path = Path(name_or_path)
        if path.suffix != ".toml":
            path = CONFIG_DIR / f"{name_or_path}.toml"
            if not path.exists():
                known = ", ".join(sorted(p.stem for p in CONFIG_DIR.glob("*.toml")))
                raise FilicError(f"unknown robot {name_or_path!r} (known: {known}; or pass a .toml path)")
        if not path.exists():
            raise FilicError(f"robot config not found: {path}")
        try:
            raw = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise FilicError(f"malformed robot config {path}: {exc}") from exc
        return RobotConfig.from_dict(raw, base=path.parent)

    @staticmethod
    def from_dict(raw: dict[str, Any], base: Path = CONFIG_DIR) -> RobotConfig:
        try:
            joints = tuple(raw["joints"])
            n = len(joints)
            ctl = raw["control"]

            def vec(section: dict[str, Any], key: str, default: list[float] | None = None) -> np.ndarray:
                value = section.get(key, default)
                if value is None:
                    raise KeyError(key)
                arr = np.asarray(value, dtype=float)
                if arr.shape != (n,):
                    raise FilicError(
                        f"robot config: {key} has {arr.size} entries, expected {n} (one per joint)"
                    )
                return arr

            control = ControlConfig(
                kp_nm_per_rad=vec(ctl, "kp_nm_per_rad"),
                kd_nm_s_per_rad=vec(ctl, "kd_nm_s_per_rad"),
                torque_limit_nm=vec(ctl, "torque_limit_nm"),
                velocity_limit_rad_s=vec(ctl, "velocity_limit_rad_s", [3.0] * n),
                joint_limit_margin_rad=float(ctl.get("joint_limit_margin_rad", 0.02)),
                max_target_step_rad=float(ctl.get("max_target_step_rad", np.pi / 24)),
                watchdog_s=float(ctl.get("watchdog_s", 0.25)),
            )
            motors = None
            if "motors" in raw:
                mot = raw["motors"]
                ids = tuple(int(i) for i in mot["ids"])
                if len(ids) != n:
                    raise FilicError(f"robot config: motors.ids has {len(ids)} entries, expected {n}")
                motors = MotorConfig(
                    ids=ids,
                    models=tuple(mot.get("models", ["generic"] * n)),
                    current_per_nm=vec(mot, "current_per_nm", [1.0] * n),
                    p_range_rad=vec(mot, "p_range_rad", [12.5] * n),
                    v_range_rad_s=vec(mot, "v_range_rad_s", [45.0] * n),
                    t_range_nm=vec(mot, "t_range_nm", [18.0] * n),
                    kp_max=float(mot.get("kp_max", 500.0)),
                    kd_max=float(mot.get("kd_max", 5.0)),
                )
            home = np.asarray(raw.get("home_q_rad", [0.0] * n), dtype=float)
            if home.shape != (n,):
                raise FilicError(f"robot config: home_q_rad has {home.size} entries, expected {n}")
            return RobotConfig(
                name=str(raw["name"]),
                mjcf=(base / raw["mjcf"]).resolve(),
                joints=joints,
                actuators=tuple(raw.get("actuators", joints)),
                tcp_site=str(raw["tcp_site"]),
                control=control,
                motors=motors,
                ft_site=raw.get("ft_site"),
                flange_body=raw.get("flange_body"),
                tool_body=raw.get("tool_body"),
                home_q_rad=home,
            )
        except KeyError as exc:
            raise FilicError(f"robot config is missing the key {exc.args[0]!r}") from exc
