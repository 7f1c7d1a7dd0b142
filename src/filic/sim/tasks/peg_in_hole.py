"""Peg-in-hole (paper section V-B, REFERENCE section 5).

The AIRBOT Play's tool is a 19 mm square peg (half-size 9.5 mm, 65 mm long; its tip is the TCP). On the desk
(z = 0) stands a block with a 20 mm square hole: 0.5 mm clearance a side, 25 mm deep, top face at z = 40 mm.
The hole centre is perturbed uniformly within +-1 mm in x and y each episode (seeded). Beyond the paper,
``perturb_height_m`` > 0 also raises or lowers the whole block uniformly within +-that each episode, so that the
height at which the peg meets the face differs between episodes (0, the default, keeps the paper's fixed block;
the draws of a 0 task are the same as before the setting existed). Also beyond the paper, ``payload_kg`` > 0 makes
the tool carry an extra mass drawn uniformly in 0..that each episode, the way a gripper holds plugs of different
weights: the plant's ``tool`` body gets it (centre of mass unchanged, inertia scaled with the mass), the digital twin
never does, and the estimator's tare at the episode's start (the arm at rest in the air) is all that removes it from
the wrench estimate; the measured joint torques keep it. The episode starts with
the TCP at (0.30, 0, 0.10) m, tool pointing down, so the hole is slightly below and in front of the peg.
Only x, y, z are commanded; the orientation is held fixed by the IK.

Success (documented test): the peg tip is inside the hole, within 5 mm of its axis in x and y, and within
1 mm of its bottom in z (true TCP position from the plant).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from filic.data.protocol import MAX_HOLE_RANGE_M
from filic.errors import FilicError
from filic.robots.config import TOOL_BODY

PEG_HALF_M = 0.0095
HOLE_HALF_M = 0.010
BLOCK_HALF_M = 0.04
HOLE_DEPTH_M = 0.025
BLOCK_TOP_M = 0.04
HOLE_BOTTOM_M = BLOCK_TOP_M - HOLE_DEPTH_M


@dataclass(frozen=True)
class PegInHoleConfig:
    """Task geometry and randomisation (m)."""

    hole_xy_m: tuple[float, float] = (0.36, 0.0)
    perturb_m: float = 0.001  # uniform +- in x and y
    perturb_height_m: float = 0.0  # uniform +- of the block (its top face and the hole's bottom) in z
    payload_kg: float = 0.0  # the tool's extra mass, uniform in 0..this each episode (kg; the twin does not know it)
    start_tcp_m: tuple[float, float, float] = (0.30, 0.0, 0.10)
    success_xy_m: float = 0.005
    success_depth_m: float = 0.001
    max_steps: int = 300  # policy steps at 25 Hz (12 s)


def add_peg_in_hole(spec: mujoco.MjSpec, cfg: PegInHoleConfig = PegInHoleConfig()) -> None:
    """Add the hole block and the global camera ``eye_side`` to a scene spec (robot already in it)."""
    mat = spec.add_material(name="hole_block")
    mat.rgba = [0.22, 0.42, 0.62, 1.0]
    block = spec.worldbody.add_body(name="hole_block", pos=[cfg.hole_xy_m[0], cfg.hole_xy_m[1], 0.0])
    wall_z = HOLE_BOTTOM_M + HOLE_DEPTH_M / 2
    wall_half_z = HOLE_DEPTH_M / 2
    side = (BLOCK_HALF_M - HOLE_HALF_M) / 2
    common = dict(type=mujoco.mjtGeom.mjGEOM_BOX, material="hole_block", condim=4, friction=[0.4, 0.005, 0.0001],
                  solref=[0.004, 1.0], solimp=[0.95, 0.99, 0.001, 0.5, 2.0], contype=1, conaffinity=1)
    block.add_geom(name="hole_floor", size=[BLOCK_HALF_M, BLOCK_HALF_M, HOLE_BOTTOM_M / 2],
                   pos=[0, 0, HOLE_BOTTOM_M / 2], **common)
    for name, pos, size in (
        ("wall_px", [HOLE_HALF_M + side, 0, wall_z], [side, BLOCK_HALF_M, wall_half_z]),
        ("wall_nx", [-HOLE_HALF_M - side, 0, wall_z], [side, BLOCK_HALF_M, wall_half_z]),
        ("wall_py", [0, HOLE_HALF_M + side, wall_z], [HOLE_HALF_M, side, wall_half_z]),
        ("wall_ny", [0, -HOLE_HALF_M - side, wall_z], [HOLE_HALF_M, side, wall_half_z]),
    ):
        block.add_geom(name=name, size=size, pos=pos, **common)
    spec.worldbody.add_camera(name="eye_side", pos=[0.56, 0.22, 0.18], mode=mujoco.mjtCamLight.mjCAMLIGHT_TARGETBODY,
                              targetbody="hole_block", fovy=40)


class PegInHoleTask:
    """Randomisation and success test on a compiled plant model that holds the task."""

    def __init__(self, model: mujoco.MjModel, cfg: PegInHoleConfig = PegInHoleConfig()) -> None:
        self.cfg = cfg
        self.model = model
        self.block = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "hole_block")
        if not 0.0 <= cfg.perturb_m <= MAX_HOLE_RANGE_M:
            raise FilicError(f"the hole's draw must be 0..{1000 * MAX_HOLE_RANGE_M:g} mm, got "
                             f"{1000 * cfg.perturb_m:g} mm")
        if not 0.0 <= cfg.perturb_height_m <= 0.01:
            raise FilicError(f"the block height perturbation must be 0..10 mm, got {1000 * cfg.perturb_height_m:g} mm")
        if not 0.0 <= cfg.payload_kg <= 1.0:
            raise FilicError(f"the tool's payload must be 0..1000 g, got {1000 * cfg.payload_kg:g} g")
        self.tool = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, TOOL_BODY)
        if cfg.payload_kg > 0 and self.tool < 0:
            raise FilicError(f"a payload needs the robot's tool body, named {TOOL_BODY!r} in its MJCF; this model has "
                             "none")
        self._tool_mass = float(model.body_mass[self.tool]) if self.tool >= 0 else 0.0
        self._tool_inertia = model.body_inertia[self.tool].copy() if self.tool >= 0 else np.zeros(3)
        self.hole_xy = np.array(cfg.hole_xy_m, dtype=float)
        self.block_dz = 0.0  # this episode's block offset in z (m)
        self.payload_kg = 0.0  # this episode's extra tool mass (kg)

    def reset(self, rng: np.random.Generator) -> np.ndarray:
        """Move the block to a perturbed hole centre (and height), load the tool with this episode's payload;
        returns the hole centre (x, y) in m. Settings at 0 draw nothing, so the other draws stay as they were."""
        offset = rng.uniform(-self.cfg.perturb_m, self.cfg.perturb_m, 2)
        self.hole_xy = np.array(self.cfg.hole_xy_m) + offset
        h = self.cfg.perturb_height_m
        self.block_dz = float(rng.uniform(-h, h)) if h > 0 else 0.0
        self.model.body_pos[self.block] = [*self.hole_xy, self.block_dz]
        self.payload_kg = float(rng.uniform(0.0, self.cfg.payload_kg)) if self.cfg.payload_kg > 0 else 0.0
        if self.tool >= 0:
            scale = (self._tool_mass + self.payload_kg) / self._tool_mass if self._tool_mass > 0 else 1.0
            self.model.body_mass[self.tool] = self._tool_mass + self.payload_kg
            self.model.body_inertia[self.tool] = self._tool_inertia * scale
        return self.hole_xy.copy()

    @property
    def block_top(self) -> float:
        """Height of the block's top face this episode (m, world)."""
        return BLOCK_TOP_M + self.block_dz

    @property
    def hole_top(self) -> np.ndarray:
        """Centre of the hole's mouth (m, world)."""
        return np.array([self.hole_xy[0], self.hole_xy[1], self.block_top])

    @property
    def hole_bottom(self) -> np.ndarray:
        return np.array([self.hole_xy[0], self.hole_xy[1], HOLE_BOTTOM_M + self.block_dz])

    def success(self, tcp_pos: np.ndarray) -> bool:
        """Peg tip inside the hole, within 5 mm of the axis and 1 mm of the bottom (true TCP position)."""
        xy_err = np.abs(np.asarray(tcp_pos[:2]) - self.hole_xy)
        return bool(np.all(xy_err <= self.cfg.success_xy_m)
                    and tcp_pos[2] <= self.hole_bottom[2] + self.cfg.success_depth_m)

    def depth_in_hole(self, tcp_pos: np.ndarray) -> float:
        """How far the peg tip is below the hole's mouth (m; negative above it)."""
        return float(self.block_top - tcp_pos[2])
