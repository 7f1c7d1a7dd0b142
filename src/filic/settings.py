"""Command-line values shared by the commands: ``FIELD=JSON`` settings (``filic train --set``, ``filic collect
--expert-set``) and ``AxB`` image sizes (``--image-size``, ``--camera-size``)."""

from __future__ import annotations

import json
from typing import Any

from filic.errors import FilicError


def parse_set(items: list[str], option: str = "--set") -> dict[str, Any]:
    """``FIELD=JSON`` items -> {field: value} (a JSON list becomes a tuple; text that is no JSON stays text;
    dashes in a field name become underscores); FilicError, naming ``option``, on an item without ``=``."""
    out: dict[str, Any] = {}
    for item in items:
        name, sep, raw = item.partition("=")
        if not sep:
            raise FilicError(f"{option} expects FIELD=JSON, got {item!r}")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        out[name.strip().replace("-", "_")] = tuple(value) if isinstance(value, list) else value
    return out


def parse_size(text: str, option: str, layout: str = "HxW", minimum: int = 16, maximum: int = 4096,
               even: bool = False) -> tuple[int, int]:
    """``AxB`` pixels -> (A, B) in the order written, ``layout`` naming it for the error (``HxW`` for image
    arrays, ``WxH`` for camera modes); FilicError, naming ``option``, unless both are integers in
    [minimum, maximum] (and even, with ``even``)."""
    try:
        a, b = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise FilicError(f"{option} takes {layout} in pixels, e.g. {_EXAMPLES.get(layout, '96x128')}, "
                         f"got {text!r}") from None
    if not (minimum <= a <= maximum and minimum <= b <= maximum):
        raise FilicError(f"{option} must be {minimum}..{maximum} pixels per side, got {text!r}")
    if even and (a % 2 or b % 2):
        raise FilicError(f"{option} must be even per side (the video codec halves the colour planes), got {text!r}")
    return a, b


_EXAMPLES = {"HxW": "96x128", "WxH": "640x480"}
