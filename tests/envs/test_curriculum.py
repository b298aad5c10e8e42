"""The curriculum rules (legged_gym's, and judged against the command), as pure functions and inside the env."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import curriculum
from envs.config import CurriculumConfig

CFG = CurriculumConfig(promote_distance=3.0, demote_fraction=0.5)
KEY = jax.random.PRNGKey(0)


def level_after(
    level: int, distance: float, speed: float = 0.5, cfg: CurriculumConfig = CFG, fell: bool = False
) -> int:
    args = (jnp.int32(level), 10, jnp.float32(distance), jnp.float32(speed), 20.0, jnp.bool_(fell))
    return int(curriculum.next_level(cfg, KEY, *args))


def test_promotes_after_walking_far() -> None:
    assert level_after(4, 3.0) == 5
    assert level_after(0, 3.5) == 1


def test_demotes_after_falling_short() -> None:
    # commanded 0.5 m/s for 20 s = 10 m, capped at 3 m; half of that is 1.5 m
    assert level_after(4, 1.49) == 3
    assert level_after(0, 0.0) == 0  # clipped at the bottom


def test_stays_in_between_and_for_slow_commands() -> None:
    assert level_after(4, 2.0) == 4
    # a 0.05 m/s command asks for 1 m in 20 s; 0.6 m is more than half of it
    assert level_after(4, 0.6, speed=0.05) == 4


def test_top_level_promotion_restarts_at_a_random_level() -> None:
    levels = [
        int(
            curriculum.next_level(
                CFG, jax.random.PRNGKey(i), jnp.int32(9), 10, jnp.float32(3.5), jnp.float32(0.5), 20.0, jnp.bool_(False)
            )
        )
        for i in range(40)
    ]
    assert all(0 <= lv <= 9 for lv in levels)
    assert len(set(levels)) > 3


def test_the_distance_rule_ignores_falls_and_never_promotes_a_turn_in_place() -> None:
    assert level_after(4, 3.0, fell=True) == 5  # (legged_gym: the distance decides)
    assert level_after(4, 0.0, speed=0.0) == 4  # turning in place or standing: no way up


def test_the_command_rule_judges_each_episode_against_its_own_command() -> None:
    cmd = dataclasses.replace(CFG, rule="command", promote_fraction=0.8)
    # 0.5 m/s for 20 s, capped at 3 m: up from 2.4 m without a fall, down under 1.5 m or on any fall
    assert level_after(4, 2.4, cfg=cmd) == 5
    assert level_after(4, 2.3, cfg=cmd) == 4
    assert level_after(4, 1.49, cfg=cmd) == 3
    assert level_after(4, 3.5, cfg=cmd, fell=True) == 3
    # a slow sidestep (0.1 m/s: 2 m asked) climbs from 1.6 m; a turn in place or a stand climbs by not falling
    assert level_after(4, 1.6, speed=0.1, cfg=cmd) == 5
    assert level_after(4, 0.1, speed=0.0, cfg=cmd) == 5
    assert level_after(4, 0.1, speed=0.0, cfg=cmd, fell=True) == 3


def test_the_command_rule_measures_progress_along_the_command_and_the_turn() -> None:
    cmd = dataclasses.replace(CFG, rule="command", promote_fraction=0.8)

    def after(progress: float, turned: float, asked: float, distance: float = 1.0) -> int:
        args = (jnp.int32(4), 10, jnp.float32(distance), jnp.float32(0.5), 20.0, jnp.bool_(False))
        return int(curriculum.next_level(cmd, KEY, *args, jnp.float32(progress), jnp.float32(turned), asked))

    # a walking turn (0.5 m/s, 0.5 rad/s) circles 1 m from its start: 9.5 m along its path and 9.5 of its 10 rad
    # climb; legged_gym's distance rule demotes the same episode (1 m from the start, under half of 3 m)
    assert after(9.5, 9.5, 10.0) == 5
    assert level_after(4, 1.0) == 3
    assert after(9.5, 5.0, 10.0) == 4  # walked but did not turn: stays
    assert after(1.0, 10.0, 10.0) == 3  # turned on the spot instead of walking: down
    # a near-zero turn (0.01 rad/s: 0.2 rad in 20 s) is judged as a held heading (within 0.3 rad)
    assert after(9.5, 0.0, 0.2) == 5
    assert after(9.5, 0.6, 0.2) == 4


def test_an_unknown_rule_is_a_config_error() -> None:
    from common.errors import ConfigError
    from envs.config import EnvConfig, validate

    bad = dataclasses.replace(EnvConfig(), curriculum=dataclasses.replace(CFG, rule="tracking"))
    with pytest.raises(ConfigError, match="curriculum.rule"):
        validate(bad)
    with pytest.raises(ConfigError, match="curriculum.promote_fraction"):
        validate(dataclasses.replace(EnvConfig(), curriculum=dataclasses.replace(CFG, promote_fraction=0.0)))


def test_disabled_keeps_the_level() -> None:
    off = dataclasses.replace(CFG, enabled=False)
    assert level_after(4, 10.0, cfg=off) == 4
    assert level_after(4, 0.0, cfg=off) == 4


@pytest.mark.slow
def test_env_applies_the_rule_at_episode_end(rollout: dict) -> None:
    """In the smoke rollout, every episode end moves the level by the rule applied to that episode."""
    checked = 0
    for prev, state in zip(rollout["states"][:-1], rollout["states"][1:]):
        for b in np.flatnonzero(np.asarray(state.done) > 0):
            old = int(prev.info["terrain_level"][b])
            new = int(state.info["terrain_level"][b])
            distance = float(state.metrics["episode/distance"][b])
            up = distance >= 0.8  # smoke config: promote_distance 0.8 m
            if up:
                assert new == old + 1 or old == 9
            else:
                assert new in (old, max(old - 1, 0))
            checked += 1
    assert checked > 0


@pytest.mark.slow
def test_env_sums_each_episode_as_the_suite_scores_it(env: object, rollout: dict) -> None:
    """The `command` rule's sums grow each step by what the suite's step_sums give for the step's state and command,
    the `distance` rule's commanded speed by that command's (not the next one's, where it changes mid-episode), and
    all start from zero with every episode."""
    from envs.commands import step_sums
    from envs.go1_env import COMMAND_SUMS
    from envs.observations import base_quantities

    dt = env.cfg.ctrl_dt
    checked = resampled = 0
    for prev, state in zip(rollout["states"][:-1], rollout["states"][1:]):
        qpos, qvel = np.asarray(state.data.qpos, np.float64), np.asarray(state.data.qvel, np.float64)
        base = base_quantities(np, qpos, qvel)
        cmd = prev.info["command"]
        value, hold, heading = (np.asarray(x, np.float64) for x in (cmd.value, cmd.heading_mode, cmd.heading))
        want = step_sums(
            np, base["lin_vel"], base["ang_vel"][:, 2], base["yaw"], qvel[:, 0:2], value, hold, heading, 1.0, dt
        )
        going = np.asarray(state.done) == 0
        want["cmd_speed_sum"] = np.linalg.norm(value[:, :2], axis=1)
        for k in (*COMMAND_SUMS, "cmd_speed_sum"):
            grew = np.asarray(state.info[k]) - np.asarray(prev.info[k])
            np.testing.assert_allclose(grew[going], want[k][going], atol=1e-4)
            assert np.all(np.asarray(state.info[k])[~going] == 0.0)  # (a fresh episode's)
        changed = np.any(np.asarray(state.info["command"].value[:, :2]) != value[:, :2], axis=1)
        resampled += int((changed & going).sum())
        checked += int(going.sum())
    assert checked > 0 and resampled > 0  # (the env fixture resamples every second: the rollout holds changes)
