"""Exponential moving average of the policy's weights (the weights a checkpoint serves for inference).

With a constant learning rate the last optimiser step is one noisy sample of the weights; the average over
the last ~1 / (1 - decay) steps is a smoother policy, and the same seed-to-seed spread shows less in the rollouts
(Polyak averaging, as diffusion-policy and many imitation-learning codes do). The decay warms up as
``min(decay, (1 + t) / (10 + t))`` after ``t`` updates, so early weights are not carried for thousands of steps.

Only floating-point parameters are averaged; buffers (normalisation statistics) are the model's own.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch


class WeightEMA:
    """The running average of ``model``'s floating-point parameters (same names, same devices)."""

    def __init__(self, model: torch.nn.Module, decay: float, updates: int = 0) -> None:
        if not 0.0 < decay < 1.0:
            raise ValueError(f"EMA decay must be in (0, 1), got {decay}")
        self.decay = decay
        self.updates = updates
        self.names = [n for n, p in model.named_parameters() if p.dtype.is_floating_point]
        params = dict(model.named_parameters())
        self.shadow = [params[n].detach().clone() for n in self.names]

    def current_decay(self) -> float:
        """The decay the next update uses (warm-up, then ``decay``)."""
        t = self.updates
        return min(self.decay, (1.0 + t) / (10.0 + t))

    @torch.no_grad()
    def update(self, model: torch.nn.Module) -> None:
        """shadow <- d * shadow + (1 - d) * weights, after one optimiser step."""
        params = dict(model.named_parameters())
        torch._foreach_lerp_(self.shadow, [params[n].detach() for n in self.names], 1.0 - self.current_decay())
        self.updates += 1

    def state_dict(self, model: torch.nn.Module) -> dict[str, torch.Tensor]:
        """``model.state_dict()`` with the averaged parameters in place of the trained ones."""
        state = dict(model.state_dict())
        state.update(zip(self.names, self.shadow, strict=True))
        return state

    @torch.no_grad()
    def load(self, state: dict[str, torch.Tensor]) -> None:
        """Restore the average from a state dict written by :meth:`state_dict`."""
        for value, name in zip(self.shadow, self.names, strict=True):
            value.copy_(state[name])

    @contextmanager
    def applied(self, model: torch.nn.Module) -> Iterator[None]:
        """Temporarily give ``model`` the averaged weights (validation), then put the trained ones back."""
        params = dict(model.named_parameters())
        saved = [params[n].detach().clone() for n in self.names]
        with torch.no_grad():
            for name, value in zip(self.names, self.shadow, strict=True):
                params[name].copy_(value)
        try:
            yield
        finally:
            with torch.no_grad():
                for name, value in zip(self.names, saved, strict=True):
                    params[name].copy_(value)
