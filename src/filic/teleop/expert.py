"""Scripted peg-in-hole expert that demonstrates like a careful person, force-guided corrections included.

Strategy (the expert knows the true hole position, the way a person sees it, but aims imperfectly):

1. approach: glide to a hover point 12 mm above the block, over the aim point, at about 6 cm/s, correcting
   the inner loop's steady-state error by watching the measured tip (an integral "visual" correction);
   then align: keep sinking slowly (5 mm/s) until the peg is over the aim point (0.2 mm) or 0.4 s passed. The
   command never stands still above the block: a demonstrator that stops there teaches a policy that sees its
   own motion (the joint torque holds the command's lead) to stay stopped, a fixed point it never leaves;
2. descend at 2 cm/s. Single-shot episodes aim at the hole (within 0.3 mm) and go straight in. With
   ``ExpertConfig(landing_speed=...)`` (``filic collect --expert-set landing_speed=0.005``, beyond the paper) the
   command slows to that speed over the last ``landing_height_m`` above the face and 1 mm below it (the tip lags
   the command), so that the peg lands gently; the impact of a landing at 2 cm/s is the largest force of most
   trials (``filic.eval.landing``);
3. touch (corrective episodes aim 0.6-4 mm off in a random direction, beyond the 0.5 mm clearance): the peg lands
   on the block's top face. The expert notices it from the estimated contact force (-f_z above 4 N, robot
   pushing down) while it sees the peg at the face (tip within 1 mm above it), or from the tip no longer following
   the command, and records the contact height. The force alone is not trusted: under DART noise the paper's
   quasi-static estimate reads 4 N or more in 83 % of free-air ticks (``filic experiment estimators``), which
   would start the search in the air, 0.5-0.8 s before the peg lands, in every demonstration;
4. search and correct: keeps a light press (target 2 mm below the contact height, adjusted to keep the press
   between 1.5 and 8 N) and slides towards the hole at 8 mm/s with a slight human wobble; the sliding shows in
   f_x/f_y (friction) and the press in f_z. When the peg drops into the mouth (tip 2 mm below the top face or
   the press force vanishes) it. Or, with ``ExpertConfig(search="spiral")`` (``filic collect --expert-search
   spiral``, beyond the paper), it searches blind, as a person who cannot see which side of the hole the peg
   landed on: the same light press, and the target runs along the contact search's spiral
   (``filic.control.contact_search.spiral_offset``) around where it touched, until the peg drops into the mouth;
   ``search="spiral_random"`` is that spiral with its first offset in a random direction at each search (a
   fixed start sends every first step to world +x, so a policy can learn the direction by heart);
5. inserts: re-centres on the hole axis and pushes down at 1.5 cm/s to 2 mm below the bottom (the bottom
   contact stops it); done when the success test holds.

Actions are commanded targets (m, world), never measured poses.

DAgger (``filic dagger``): after ``follow(command)`` the expert labels a state that another controller (a
policy) reached. It goes on from the command the robot executed instead of its own last target, except in the
approach (it leads the peg as its own approach does) and the search (see ``follow``), and its phase follows what
it sees: a command already below the hover height moves sideways (no climb back), the peg resting on the face
with the command below it (or a press above 1.5 N) starts the search, a peg in the mouth inserts, and a command
that leads the peg by more than 4 mm on the face is pulled back.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from filic.control.contact_search import spiral_offset
from filic.errors import FilicError
from filic.sim.tasks.peg_in_hole import PegInHoleTask

OUTER_DT = 1.0 / 25.0
# Kept in a recording's record (``expert_version``), so that a resumed recording is one expert's. 1 (records
# without the key): the touch cue trusted the force estimate alone; 2: only with the peg at the face.
EXPERT_VERSION = 2
# How the expert searches once the peg lands on the face: "direct" slides towards the hole it sees (the paper's
# force-guided correction), "spiral" searches blind around its contact point, starting towards world +x, and
# "spiral_random" the same from a random start direction at each search. Kept in the record (``expert_search``).
EXPERT_SEARCHES = ("direct", "spiral", "spiral_random")


@dataclass(frozen=True)
class ExpertConfig:
    """Speeds (m/s), heights (m), forces (N) and aiming errors (m) of the scripted expert."""

    approach_speed: float = 0.06
    approach_lead_m: float = 0.0047  # the command's lead over the peg in the expert's own approach (measured)
    descend_speed: float = 0.02
    search_speed: float = 0.008
    insert_speed: float = 0.015
    hover_m: float = 0.012
    align_speed: float = 0.005
    press_depth_m: float = 0.002
    touch_force_n: float = 4.0
    touch_height_m: float = 0.001  # the force cue counts with the tip at most this far above the face
    single_shot_aim_error_m: float = 0.0003
    corrective_aim_error_m: tuple[float, float] = (0.0006, 0.004)
    wobble_m_s: float = 0.002
    search: str = "direct"  # one of EXPERT_SEARCHES
    landing_speed: float | None = None  # None: the whole descent at descend_speed
    landing_height_m: float = 0.003  # the landing speed holds from this far above the face to 1 mm below it

    def __post_init__(self) -> None:
        if self.search not in EXPERT_SEARCHES:
            raise FilicError(f"the expert's search must be one of {', '.join(EXPERT_SEARCHES)}, not {self.search!r}")
        speeds = (self.approach_speed, self.descend_speed, self.search_speed, self.insert_speed, self.align_speed)
        if not all(np.isfinite(v) and v > 0 for v in speeds):
            raise FilicError("the expert's speeds must be positive (m/s)")
        if self.landing_speed is not None and not 0.0 < self.landing_speed <= self.descend_speed:
            raise FilicError(f"the expert's landing_speed must be in (0, descend_speed = {self.descend_speed:g}] m/s, "
                             f"got {self.landing_speed:g}")
        if not 0.0 <= self.landing_height_m <= self.hover_m:
            raise FilicError(f"the expert's landing_height_m must be in [0, hover_m = {self.hover_m:g}] m, "
                             f"got {self.landing_height_m:g}")

    def descent_speed_at(self, target_z: float, face_z: float) -> float:
        """The descent's command speed (m/s) with the command at height ``target_z`` over a face at ``face_z``."""
        if self.landing_speed is not None and face_z - 0.001 < target_z <= face_z + self.landing_height_m:
            return self.landing_speed
        return self.descend_speed


def expert_config(search: str = "direct", overrides: dict[str, Any] | None = None) -> ExpertConfig:
    """``ExpertConfig`` with ``search`` and the recording's ``overrides`` (``filic collect --expert-set``, field:
    value); FilicError on an unknown field or a value of the wrong kind."""
    settable = [f.name for f in fields(ExpertConfig) if f.name != "search"]
    values: dict[str, Any] = {}
    for name, value in (overrides or {}).items():
        if name == "search":
            raise FilicError("the expert's search is --expert-search, not --expert-set")
        if name not in settable:
            raise FilicError(f"the expert has no setting {name!r} (known: {', '.join(settable)})")
        default = getattr(ExpertConfig(), name)
        if isinstance(default, tuple):
            if not (isinstance(value, (list, tuple)) and len(value) == len(default) and all(map(_is_number, value))):
                raise FilicError(f"the expert's {name} takes a list of {len(default)} numbers, got {value!r}")
            values[name] = tuple(float(v) for v in value)
        else:
            if not _is_number(value):
                raise FilicError(f"the expert's {name} takes a number, got {value!r}")
            values[name] = float(value)
    return ExpertConfig(search=search, **values)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and bool(np.isfinite(value))


class ScriptedExpert:
    """One episode's expert. ``act(tip_pos, wrench)`` -> next target (m, world). ``phase`` says where it is."""

    def __init__(self, task: PegInHoleTask, corrective: bool, rng: np.random.Generator,
                 config: ExpertConfig = ExpertConfig()) -> None:
        self.task, self.cfg, self.rng = task, config, rng
        self.corrective = corrective
        angle = rng.uniform(0.0, 2 * np.pi)
        lo, hi = config.corrective_aim_error_m if corrective else (0.0, config.single_shot_aim_error_m)
        radius = rng.uniform(lo, hi)
        self.aim_xy = task.hole_xy + radius * np.array([np.cos(angle), np.sin(angle)])
        self.phase = "approach"
        self.target: np.ndarray | None = None
        self.contact_z: float | None = None
        self.events: list[tuple[str, int]] = []
        self._step = 0
        self._stalled = 0
        self._servo = np.zeros(2)  # visual correction of the inner loop's steady-state error (m)
        self._align_steps = 0
        self._following = False
        self._search_centre = np.zeros(2)  # the blind search's centre: the target (m, world x/y) at the touch
        self._search_ticks = 0
        self._search_angle = 0.0  # the blind spiral's start direction (rad from world +x)

    def follow(self, command: np.ndarray) -> None:
        """Go on from ``command`` (m, world), the target the robot actually executed, not the expert's own.

        Except in the approach and the search, where a label "the policy's command plus a step" teaches a policy
        that sees its own command (the joint torque holds the command's lead over the peg) to copy it: measured,
        such labels left a peg stuck on the face for ever, and a ``pos_jt`` policy at the start. The approach's
        label is the peg's position plus the lead the expert's own approach keeps (4.7 mm towards the hover
        point); the search's progress is its own command's growing lead over a peg that friction holds, which no
        single observation shows, so it goes on from the expert's own last target."""
        self._following = True
        if self.phase != "search":
            self.target = np.array(command, dtype=float)

    def _observed_phase(self, tip: np.ndarray, press: float) -> None:
        """DAgger: jump to the phase that the state shows (contact or mouth), whatever the episode's history."""
        if self.phase in ("approach", "align", "descend"):
            assert self.target is not None
            pressing = press > 1.5 or self.target[2] < tip[2] - 0.0015  # a light press is contact enough
            self._contact_or_mouth(tip, touching=pressing and tip[2] < self.task.block_top + 0.0005)

    def _contact_or_mouth(self, tip: np.ndarray, touching: bool) -> None:
        """Search from the contact height when the peg, above the mouth, is ``touching`` the face; insert when
        it is 3 mm into the mouth."""
        if tip[2] > self.task.block_top - 0.001:
            if touching:
                self._start_search(tip)
                self._event("touch")
        elif tip[2] < self.task.block_top - 0.003:
            self.phase = "insert"
            self._event("insertion")

    def _start_search(self, tip: np.ndarray) -> None:
        """Search from the tip's height, the blind spiral centred on the present target."""
        assert self.target is not None
        self.contact_z = float(tip[2])
        self.phase = "search"
        self._search_centre = self.target[:2].copy()
        self._search_ticks = 0
        if self.cfg.search == "spiral_random":
            self._search_angle = float(self.rng.uniform(0.0, 2.0 * np.pi))

    def _move_towards(self, goal: np.ndarray, speed: float) -> bool:
        """Advance the target towards ``goal`` at ``speed``; True once it is there."""
        assert self.target is not None
        delta = goal - self.target
        dist = float(np.linalg.norm(delta))
        step = speed * OUTER_DT
        if dist <= step:
            self.target = goal.copy()
            return True
        self.target = self.target + delta / dist * step
        return False

    def _direct_search_step(self, tip: np.ndarray) -> np.ndarray:
        """The direct search's x/y step of the target (m): towards the hole at ``search_speed`` with a slight
        wobble, never letting the command lead the peg by more than 4 mm."""
        assert self.target is not None
        cfg = self.cfg
        to_hole = self.task.hole_xy - tip[:2]
        dist = float(np.linalg.norm(to_hole))
        wobble = self.rng.normal(0.0, cfg.wobble_m_s, 2) * OUTER_DT
        step_xy = to_hole / max(dist, 1e-9) * min(dist, cfg.search_speed * OUTER_DT) + wobble
        lead = self.target[:2] + step_xy - tip[:2]
        if np.linalg.norm(lead) > 0.004:
            step_xy = np.zeros(2)
            if self._following:  # someone else's command ran ahead: bring it back to 4 mm ahead of the peg
                ahead = tip[:2] + to_hole / max(dist, 1e-9) * min(dist, 0.004)
                back = ahead - self.target[:2]
                pull = 2 * cfg.search_speed * OUTER_DT
                step_xy = back * min(1.0, pull / max(float(np.linalg.norm(back)), 1e-9))
        return step_xy

    def _event(self, name: str) -> None:
        self.events.append((name, self._step))

    def act(self, tip: np.ndarray, wrench: np.ndarray) -> np.ndarray:
        """The next target given the TCP position (m) and the estimated wrench (robot on environment)."""
        cfg = self.cfg
        if self.target is None:
            self.target = np.array(tip, dtype=float)
        self._step += 1
        press = -float(wrench[2])  # > 0 when the robot pushes down
        if self.phase in ("align", "descend") and tip[2] > self.task.block_top + 0.001:
            # a person watches the peg, not the command: integrate the aiming error of the measured tip
            self._servo = np.clip(self._servo + 0.3 * (self.aim_xy - tip[:2]), -0.004, 0.004)
        aim = self.aim_xy + self._servo
        if self._following:
            self._observed_phase(tip, press)
        if self.phase == "approach":
            hover = np.array([*aim, self.task.block_top + cfg.hover_m])
            low = self._following and self.target[2] < hover[2]
            if low:  # a policy already below the hover height: come over the aim sideways, then descend
                hover[2] = self.target[2]
            if self._following:  # lead the peg as the expert's own approach leads it, whatever was commanded
                self.target = np.array(tip, dtype=float)
                arrived = self._move_towards(hover, cfg.approach_lead_m / OUTER_DT)
            else:
                arrived = self._move_towards(hover, cfg.approach_speed)
            if arrived:
                self.phase = "descend" if low else "align"
                self._align_steps = 0
        elif self.phase == "align":  # sink slowly until the peg is over the aim point (or 0.4 s passed)
            self._align_steps += 1
            z = self.task.block_top + cfg.hover_m - cfg.align_speed * OUTER_DT * self._align_steps
            if self._following:  # never lift a command that is already lower; keep it sinking
                z = min(z, float(self.target[2]) - cfg.align_speed * OUTER_DT)
            self.target = np.array([*aim, z])
            if np.linalg.norm(self.aim_xy - tip[:2]) < 0.0002 or self._align_steps >= 10:
                self.phase = "descend"
        elif self.phase == "descend":
            goal = np.array([*aim, self.task.hole_bottom[2] - 0.002])
            self._move_towards(goal, cfg.descent_speed_at(float(self.target[2]), self.task.block_top))
            lag = self.target[2] - tip[2]
            self._stalled = self._stalled + 1 if lag < -0.006 else 0
            at_face = tip[2] < self.task.block_top + cfg.touch_height_m
            self._contact_or_mouth(tip, touching=(press > cfg.touch_force_n and at_face) or self._stalled >= 3)
        elif self.phase == "search":
            assert self.contact_z is not None
            if not any(e[0] == "correction" for e in self.events):
                self._event("correction")
            if press < 1.5:  # keep a gentle contact: press a little harder when the force fades
                self.contact_z -= 0.0005
            elif press > 8.0:
                self.contact_z += 0.0003
            if cfg.search != "direct":  # blind: the hole's side unknown, spiral around where it touched
                xy = self._search_centre + spiral_offset(self._search_ticks, start_angle=self._search_angle)
                self._search_ticks += 1
            else:  # slide the peg (not the command) towards the hole; friction makes the command lead the tip
                xy = self.target[:2] + self._direct_search_step(tip)
            self.target = np.array([*xy, self.contact_z - cfg.press_depth_m])
            if tip[2] < self.task.block_top - 0.002:
                self.phase = "insert"
                self._event("insertion")
        elif self.phase == "insert":
            goal = np.array([*(self.task.hole_xy + self._servo), self.task.hole_bottom[2] - 0.002])
            self.target[:2] = goal[:2]
            self._move_towards(goal, cfg.insert_speed)
            if press > 15.0 and tip[2] > self.task.block_top - 0.002:  # not in the mouth after all: back off, search
                self.target[2] = tip[2] + 0.001
                self._start_search(tip)
        return self.target.copy()
