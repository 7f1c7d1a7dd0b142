"""How much more of the true contact force the recorded wrench carries than the joint torques, by a linear readout.

    python scripts/cue_equivalence.py DATASET [--folds 5]

The policies read either ``observation.effort`` (the measured joint torques, Nm: ``pos_jt``) or
``observation.wrench`` (the estimate, N and Nm, world: ``pos_ef``), each beside the EE position. The estimate is
pinv(J(q)^T) (tau - tau_inv(q) - tare): if J and the twin's gravity barely change over the task's poses, it is
nearly a fixed linear function of the torques, which the policy's first layer can learn; only the tare (a
per-episode offset, which a single frame does not show) is out of a frame's reach. This fits, over every frame of
the recording, the plant's true contact force (``observation.wrench_true`` f_x, f_y, f_z) as an affine function of
each input (with the EE position and joint angles beside it, as the policy has them) and gives the held-out R^2
(episodes split into ``--folds`` folds), and the same for the wrench as an affine function of the torques.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from filic.data.lerobot import LeRobotDataset
from filic.errors import FilicError


def held_out_r2(x: np.ndarray, y: np.ndarray, groups: np.ndarray, folds: int) -> np.ndarray:
    """Per column of ``y``, 1 - SSE/SST of the least-squares affine fit of y on x, each fold of episodes
    (``groups``) predicted by a fit on the others."""
    pred = np.empty_like(y)
    design = np.hstack([x, np.ones((len(x), 1))])
    fold = groups % folds
    for k in range(folds):
        train, test = fold != k, fold == k
        coef, *_ = np.linalg.lstsq(design[train], y[train], rcond=None)
        pred[test] = design[test] @ coef
    return 1.0 - ((y - pred) ** 2).sum(0) / ((y - y.mean(0)) ** 2).sum(0)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("--folds", type=int, default=5)
    args = parser.parse_args(argv)
    try:
        if args.folds < 2:
            raise FilicError("--folds must be at least 2")
        ds = LeRobotDataset.open(args.dataset)
        keys = ("observation.state", "observation.joint_pos", "observation.effort", "observation.wrench",
                "observation.wrench_true")
        parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
        groups = []
        for i in range(ds.num_episodes):
            ep = ds.episode(i)
            for k in keys:
                parts[k].append(np.asarray(ep[k], dtype=float))
            groups.append(np.full(len(parts[keys[0]][-1]), i))
        data = {k: np.concatenate(v) for k, v in parts.items()}
        g = np.concatenate(groups)
        truth = data["observation.wrench_true"][:, :3]
        pose = np.hstack([data["observation.state"], data["observation.joint_pos"]])
        contact = np.linalg.norm(truth, axis=1) >= 1.0
        print(f"{ds.num_episodes} episodes, {len(g)} frames, {contact.mean():.0%} in contact (|F_true| >= 1 N)")
        rows = {"EE position + joint angles alone": pose,
                "+ joint torques (pos_jt's cue)": np.hstack([pose, data["observation.effort"]]),
                "+ estimated wrench (pos_ef's cue)": np.hstack([pose, data["observation.wrench"]]),
                "+ both": np.hstack([pose, data["observation.effort"], data["observation.wrench"]])}
        print("held-out R^2 of the true contact force f_x / f_y / f_z:")
        for name, x in rows.items():
            r2 = held_out_r2(x, truth, g, args.folds)
            print(f"  {name:36s} {r2[0]:.3f} / {r2[1]:.3f} / {r2[2]:.3f}")
        r2 = held_out_r2(np.hstack([pose, data["observation.effort"]]), data["observation.wrench"], g, args.folds)
        print("held-out R^2 of the estimated wrench from the pose and the joint torques, f_x f_y f_z m_x m_y m_z: "
              + " ".join(f"{v:.3f}" for v in r2))
    except (FilicError, OSError, KeyError, ValueError) as e:
        print(f"cue_equivalence: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
