"""Command sampling: the configured ranges, and the sidestep share."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from envs import commands
from envs.config import CommandConfig


def draw(cfg: CommandConfig, n: int = 4000) -> commands.Command:
    return jax.jit(jax.vmap(lambda k: commands.sample(cfg, k)))(jax.random.split(jax.random.PRNGKey(0), n))


def test_commands_stay_in_their_ranges() -> None:
    cfg = CommandConfig()
    v = np.asarray(draw(cfg).value)
    for i, (lo, hi) in enumerate((cfg.lin_vel_x, cfg.lin_vel_y, cfg.yaw_rate)):
        assert lo <= v[:, i].min() and v[:, i].max() <= hi
    planar = np.hypot(v[:, 0], v[:, 1])
    assert not ((planar > 0) & (planar < cfg.zero_below)).any()  # small planar commands are 'stand still'


def test_lateral_prob_makes_that_share_pure_sidesteps_and_leaves_the_other_draws_alone() -> None:
    """commands.lateral_prob: vx = 0 in that share of the draws (binomial, 4000 draws: 0.3 +- 0.03 at 4.1 sigma),
    every other value exactly as drawn without it."""
    base = draw(CommandConfig())
    side = draw(dataclasses.replace(CommandConfig(), lateral_prob=0.3))
    vx_base, vx = np.asarray(base.value[:, 0]), np.asarray(side.value[:, 0])
    zeroed = (vx == 0) & (vx_base != 0)
    assert abs(zeroed.mean() - 0.3) < 0.03
    np.testing.assert_array_equal(vx[~zeroed], vx_base[~zeroed])
    moving = np.asarray(side.value[:, 1]) != 0  # (a sidestep under zero_below stands still)
    np.testing.assert_array_equal(np.asarray(side.value[moving, 1:]), np.asarray(base.value[moving, 1:]))
    np.testing.assert_array_equal(np.asarray(side.heading), np.asarray(base.heading))
    np.testing.assert_array_equal(np.asarray(side.heading_mode), np.asarray(base.heading_mode))
