"""The ``filic`` command: a thin router; every subcommand lives next to the code it drives.

Each route names a ``module:function`` taking ``argv: list[str]`` and returning an exit status. Modules are
imported lazily so that ``filic --help`` is instant and one broken subsystem cannot break the others.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable

from filic.errors import FilicError

ROUTES: dict[tuple[str, ...], tuple[str, str]] = {
    ("demo",): (
        "filic.eval.demo:main",
        "the main job: the whole pipeline, small and fast, on the simulated arm",
    ),
    ("estimator", "static-load"): ("filic.estimation.experiments:static_load_main", "paper Fig. 4 protocol"),
    ("estimator", "dynamic"): ("filic.estimation.dynamic:dynamic_main", "moving and contact vs truth"),
    ("bench", "estimator"): ("filic.estimation.bench:main", "estimator speed, online and offline"),
    ("bench", "control"): (
        "filic.control.bench:main",
        "tracking, contact force, host tick, real-time factor",
    ),
    ("bench", "policy"): ("filic.policy.bench:main", "policy tick latency per preset and backend"),
    ("control", "faults"): ("filic.control.faults:main", "fault-injection suite of the inner loop"),
    ("hardware", "hold"): (
        "filic.hardware.bringup:main",
        "bring-up: enable the arm, hold its pose, read the wrench estimate live (--sim: over a virtual CAN bus)",
    ),
    ("hardware", "run"): (
        "filic.hardware.run_policy:main",
        "a trained policy on the arm: cameras, the policy at 25 Hz, the inner loop in its own thread (--sim too)",
    ),
    ("hardware", "calibrate"): (
        "filic.hardware.calibrate:main",
        "the estimator's calibration of an arm over its bus: torque constants (known mass), friction (--sim too)",
    ),
    ("hardware", "collect"): (
        "filic.hardware.collect:main",
        "record teleoperated demonstrations on the arm (cameras, haptics, the inner loop in its own thread; --sim too)",
    ),
    ("collect",): ("filic.teleop.collect:main", "record demonstrations as a LeRobotDataset v3.0"),
    ("dagger",): ("filic.teleop.dagger:main", "the expert relabels a policy's rollouts (one DAgger round)"),
    ("dataset", "check"): ("filic.data.check:main", "validate a LeRobotDataset v3.0 folder"),
    ("view",): ("filic.data.view:main", "picture and rerun .rrd of one episode"),
    ("train",): ("filic.policy.train:main", "train a FILIC policy (also under torchrun)"),
    ("eval",): ("filic.eval.rollout:main", "roll out a checkpoint through the full dual loop"),
    ("experiment", "table2"): ("filic.eval.table2:main", "paper Table II ablation in simulation"),
    ("experiment", "fig3"): ("filic.eval.fig3:main", "force traces of demonstrations with contact events"),
    ("experiment", "estimators"): (
        "filic.eval.estimator_task:main",
        "every wrench estimator vs plant truth during expert demonstrations",
    ),
}


def _usage() -> str:
    lines = ["usage: filic <command> [options]   (filic <command> --help for its options)", "", "commands:"]
    for words, (_, text) in ROUTES.items():
        lines.append(f"  {' '.join(words):<24} {text}")
    return "\n".join(lines)


def _resolve(target: str) -> Callable[[list[str]], int]:
    module_name, func_name = target.split(":")
    module = importlib.import_module(module_name)
    func: Callable[[list[str]], int] = getattr(module, func_name)
    return func


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``filic`` console command."""
    args = list(sys.argv[1:] if argv is None else argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    if not args or args[0] in ("-h", "--help"):
        print(_usage())
        return 0
    if args[0] == "--version":
        from filic import __version__

        print(__version__)
        return 0
    for n in (2, 1):
        key = tuple(args[:n])
        if key in ROUTES:
            try:
                func = _resolve(ROUTES[key][0])
                return int(func(args[n:]) or 0)
            except FilicError as exc:
                print(f"filic: error: {exc}", file=sys.stderr)
                return 2
            except KeyboardInterrupt:
                print("filic: interrupted", file=sys.stderr)
                return 130
    print(f"filic: error: unknown command {' '.join(args[:2])!r}\n\n{_usage()}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
