"""``FIELD=JSON`` command-line settings (``filic train --set``, ``filic collect --expert-set``)."""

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
