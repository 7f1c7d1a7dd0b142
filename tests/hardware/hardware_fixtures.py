"""Helpers of the hardware tests (fixtures live in conftest.py)."""

from __future__ import annotations

from typing import Any

import pytest


def interrupt_after(monkeypatch: pytest.MonkeyPatch, owner: type, name: str, calls: int) -> None:
    """``owner.name`` raises KeyboardInterrupt (Ctrl-C) on its call after ``calls`` calls that run as they do."""
    real = getattr(owner, name)
    made: list[int] = []

    def interrupted(self: Any, *args: Any, **kwargs: Any) -> Any:
        made.append(1)
        if len(made) > calls:
            raise KeyboardInterrupt
        return real(self, *args, **kwargs)

    monkeypatch.setattr(owner, name, interrupted)
