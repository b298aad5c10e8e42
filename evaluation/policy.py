"""What the suite evaluates: a policy maps a batch of observations to actions.

Policies are given as picklable zero-argument factories (`PolicyFactory`) so worker processes can build their
own copy; a policy is told which episodes just started (stateful students reset their history there).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from envs import robot


class Policy(Protocol):
    """obs: {"proprio": [E, p], "privileged": [E, q]}; first: [E] bool (episode just started) -> actions [E, 12]."""

    def __call__(self, obs: dict[str, np.ndarray], first: np.ndarray) -> np.ndarray: ...


PolicyFactory = Callable[[], Policy]


class ZeroPolicy:
    """Holds the standing pose (action 0): a scripted baseline with known outcomes."""

    def __call__(self, obs: dict[str, np.ndarray], first: np.ndarray) -> np.ndarray:
        return np.zeros((obs["proprio"].shape[0], robot.NUM_JOINTS), np.float32)


def zero_policy() -> Policy:
    return ZeroPolicy()
