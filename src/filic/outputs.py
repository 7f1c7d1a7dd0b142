"""Where experiments and benchmarks put their results: ``OUT/metrics.json``, plots, reports.

See ``shared/CONTRACT.md``: every command writes its figures to ``OUT/metrics.json``.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from filic.errors import FilicError

T = TypeVar("T")


def prepare_out(path: str | os.PathLike[str]) -> Path:
    """Create the output folder (and parents); a clear error if it cannot be made."""
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FilicError(f"cannot create output folder {out}: {exc.strerror}") from exc
    return out


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def write_json(path: str | os.PathLike[str], data: dict[str, Any]) -> Path:
    """Write JSON atomically (temp file + rename); numpy values become plain numbers, NaN becomes null."""
    target = Path(path)
    tmp = target.with_name(target.name + ".tmp")
    tmp.write_text(json.dumps(_jsonable(data), indent=2) + "\n")
    os.replace(tmp, target)
    return target


def write_metrics(out: str | os.PathLike[str], metrics: dict[str, Any]) -> Path:
    """Write ``OUT/metrics.json``."""
    return write_json(Path(out) / "metrics.json", metrics)


def progress(
    iterable: Iterable[T], desc: str, total: int | None = None, disable: bool | None = None
) -> Iterator[T]:
    """A tqdm progress bar on stderr; silent when stderr is not a terminal unless FILIC_PROGRESS=1."""
    yield from progress_bar(total, desc, disable, iterable)


def progress_bar(total: int | None, desc: str, disable: bool | None = None, iterable: Iterable[T] | None = None) -> Any:
    """A tqdm bar, shown as ``progress`` shows its; without ``iterable``, one to update by hand (``update``,
    ``set_postfix_str``, ``close``)."""
    from tqdm import tqdm

    if disable is None:
        disable = not (sys.stderr.isatty() or os.environ.get("FILIC_PROGRESS") == "1")
    return tqdm(iterable, desc=desc, total=total, disable=disable, dynamic_ncols=True, leave=False)


def summary(line: str) -> None:
    """The one-line summary every command prints at the end."""
    print(line, flush=True)
