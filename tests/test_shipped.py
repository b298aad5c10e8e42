"""Every checkpoint shipped under checkpoints/ loads, matches its own env's observation layout, and acts."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

from envs import observations

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHIPPED = sorted(p.parent for p in (ROOT / "checkpoints").glob("**/config.json"))


def test_the_shipped_checkpoints_are_found() -> None:
    names = {str(p.relative_to(ROOT / "checkpoints")) for p in SHIPPED}
    assert {"teacher", "student", "bc", "v2/teacher", "v2/student", "v1/teacher", "v1/student", "v1/bc"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT / "checkpoints")))
def test_a_shipped_checkpoint_loads_and_acts(path: pathlib.Path) -> None:
    from pipeline.policies import policy_factories

    env_cfg, factories = policy_factories((str(path),))  # checks the layout against the checkpoint's env
    (factory,) = factories.values()
    obs = {k: np.zeros((2, n), np.float32) for k, n in observations.sizes(env_cfg).items()}
    actions = np.asarray(factory()(obs, np.ones(2, bool)))
    assert actions.shape == (2, 12) and np.all(np.isfinite(actions))
