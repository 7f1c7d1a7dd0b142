"""Keep the evidence of table2 OUTs in a small folder that outlives the runs (checkpoints and datasets are not kept).

    python scripts/archive_outs.py OUT [OUT ...] --to results/NAME

Per OUT, ``DEST/<OUT's name>/`` gets its ``metrics.json``, ``report.md``, ``table2.png``, every evaluation's
``metrics.json`` (``eval*/<variant>/``, each trial's record) and every training's ``runs/<variant>/metrics.json``;
its recording's record (``meta/filic_collection.json``: the protocol, the seed, every attempt) goes once per
recording to ``DEST/recordings/<name>/``, and the archived ``metrics.json`` names it by a path relative to the OUT.
About 0.2 MB per OUT. ``scripts/pool_seeds.py`` then works on the archived OUTs as on the OUTs themselves:
``python scripts/pool_seeds.py DEST/OUT_A DEST/OUT_B --across-recordings``.

An archived OUT that exists already is refused unless its files are the same (a rerun of the archive is a no-op);
two recordings of one name with different records are refused.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from filic.data.collection import COLLECTION_PATH, collection_path
from filic.errors import FilicError
from filic.eval.table2 import table2_dataset

RECORDINGS = "recordings"


def _recording_name(root: Path) -> str:
    """A recording's folder name in the archive: its parent's name where it is ``.../NAME/dataset``."""
    root = root.resolve()
    return root.parent.name if root.name == "dataset" else root.name


def _put(src: Path, dest: Path, data: bytes | None = None) -> None:
    """Write ``data`` (default: ``src``'s bytes) to ``dest``; FilicError where ``dest`` holds something else."""
    data = src.read_bytes() if data is None else data
    if dest.exists():
        if dest.read_bytes() != data:
            raise FilicError(f"{dest} exists with other contents (from another OUT or run?); archive elsewhere")
        return
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_suffix(dest.suffix + ".part")
    tmp.write_bytes(data)
    os.replace(tmp, dest)


def archive_out(out: Path, dest: Path) -> list[Path]:
    """Archive one table2 OUT into ``dest`` (see the module's docstring); returns the files written or kept."""
    metrics_path = out / "metrics.json"
    if not metrics_path.exists():
        raise FilicError(f"{out} has no metrics.json: not a finished table2 OUT")
    try:
        metrics = json.loads(metrics_path.read_text())
    except json.JSONDecodeError as exc:
        raise FilicError(f"corrupt {metrics_path}: {exc.msg}") from None
    root = table2_dataset(out)
    record = collection_path(root)
    if not record.exists():
        raise FilicError(f"{out}'s recording {root} holds no FILIC record ({COLLECTION_PATH})")
    evals = sorted(out.glob("eval*/*/metrics.json"))
    if not evals:
        raise FilicError(f"{out} has no evaluations (eval*/<variant>/metrics.json)")
    target = dest / out.resolve().name
    recording = dest / RECORDINGS / _recording_name(root)
    written = [recording / COLLECTION_PATH]
    _put(record, written[0])
    metrics["dataset"] = os.path.relpath(recording, target)
    written.append(target / "metrics.json")
    _put(metrics_path, written[-1], (json.dumps(metrics, indent=2) + "\n").encode())
    for path in [*evals, *sorted(out.glob("runs/*/metrics.json")),
                 *(out / name for name in ("report.md", "table2.png") if (out / name).exists())]:
        written.append(target / path.relative_to(out))
        _put(path, written[-1])
    return written


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("outs", nargs="+", type=Path, help="finished table2 OUT folders")
    parser.add_argument("--to", type=Path, required=True, help="the archive folder (e.g. results/payload)")
    args = parser.parse_args(argv)
    try:
        if len({out.resolve().name for out in args.outs}) < len(args.outs):
            raise FilicError("two OUTs share a folder name: their archives would collide")
        for out in args.outs:
            files = archive_out(out, args.to)
            size = sum(f.stat().st_size for f in files)
            print(f"{out} -> {args.to / out.resolve().name}: {len(files)} files, {size / 1e3:.0f} kB")
    except (FilicError, OSError) as e:
        print(f"archive_outs: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
