"""The task rollout runs the CPU suite's commands and judges each env's episode as the suite judges its own."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from envs.config import CommandConfig
from evaluation.episodes import COMMANDS
from student import segments

DT = 0.02


def drive(index: np.ndarray, lin_vel: np.ndarray, yaw_rate: np.ndarray, seconds: float) -> segments.Sums:
    """Sums of envs of classes `index` [B] moving with constant base-frame planar velocity [B, 2] and yaw rate [B]
    for `seconds`, upright, starting to face world x (the heading they hold)."""
    n = len(index)
    cmd = segments.commands_for(CommandConfig(), jnp.asarray(index), jnp.zeros(n))
    sums, yaw = segments.zeros(n), np.zeros(n, np.float32)
    for _ in range(int(round(seconds / DT))):
        c, s = np.cos(yaw), np.sin(yaw)
        world = np.stack([c * lin_vel[:, 0] - s * lin_vel[:, 1], s * lin_vel[:, 0] + c * lin_vel[:, 1]], axis=1)
        qpos = jnp.zeros((n, 19)).at[:, 3:7].set(np.stack([np.cos(yaw / 2), 0 * c, 0 * c, np.sin(yaw / 2)], axis=1))
        qvel = jnp.zeros((n, 18)).at[:, 0:2].set(world).at[:, 5].set(yaw_rate)
        sums = segments.add(sums, jnp.ones(n, bool), qpos, qvel, cmd, DT)
        yaw = yaw + yaw_rate * DT
    return sums


def test_the_rollouts_classes_are_the_suites_single_command_episodes() -> None:
    assert tuple(k for k in COMMANDS if k != "change") == segments.CLASSES
    cmd = segments.commands_for(CommandConfig(), segments.classes(7), jnp.full(7, 0.3))
    for k, name in enumerate(segments.CLASSES):
        (seg,) = COMMANDS[name]
        np.testing.assert_allclose(np.asarray(cmd.value[k, :2]), seg.command[:2])
        assert bool(cmd.heading_mode[k]) == seg.hold_heading
        assert float(cmd.value[k, 2]) == (0.0 if seg.hold_heading else seg.command[2])  # facing its heading
    assert int(segments.classes(7)[6]) == 0 and np.all(np.asarray(cmd.heading) == np.float32(0.3))


def test_an_episode_passes_only_where_the_suite_would_count_it() -> None:
    lateral, turning, stand = (segments.CLASSES.index(n) for n in ("lateral", "turning", "stand"))
    # a sidestep at 0.4 m/s: 85% and 75% of the speed; turning 0.5 m/s + 0.5 rad/s: 90% and 70% of the yaw
    # asked for; standing: drifting 0.08 and 0.2 m/s for 5 s (0.4 and 1.0 m); a sidestep that turns away from its
    # heading at 0.2 rad/s (0.5 rad mean error)
    index = np.array([lateral, lateral, turning, turning, stand, stand, lateral])
    lin = np.array([[0, 0.34], [0, 0.30], [0.5, 0], [0.5, 0], [0.08, 0], [0.2, 0], [0, 0.4]], np.float32)
    yaw = np.array([0, 0, 0.45, 0.35, 0, 0, 0.2], np.float32)
    sums = drive(index, lin, yaw, 5.0)
    ok = segments.passed(sums, jnp.zeros(7, bool))
    assert np.asarray(ok).tolist() == [True, False, True, False, True, False, False]
    np.testing.assert_allclose(np.asarray(sums["progress"][:2]), [1.7, 1.5], rtol=1e-4)  # against 2.0 m asked for
    fell = jnp.zeros(7, bool).at[0].set(True)
    assert not bool(segments.passed(sums, fell)[0])  # a fall fails whatever was tracked


def test_steps_of_envs_no_longer_counting_add_nothing() -> None:
    sums = drive(np.array([0, 0]), np.full((2, 2), 0.5, np.float32), np.zeros(2, np.float32), 1.0)
    cmd = segments.commands_for(CommandConfig(), jnp.array([0, 0]), jnp.zeros(2))
    qpos, qvel = jnp.zeros((2, 19)).at[:, 3].set(1.0), jnp.ones((2, 18))
    after = segments.add(sums, jnp.array([False, True]), qpos, qvel, cmd, DT)
    assert float(after["progress"][0]) == float(sums["progress"][0]) and float(after["commanded"][0]) == float(
        sums["commanded"][0]
    )
    assert float(after["progress"][1]) > float(sums["progress"][1])


def test_class_success_is_the_share_of_each_class_envs_that_passed() -> None:
    index = segments.classes(12)  # two envs of each class
    success = jnp.zeros(12, bool).at[0].set(True).at[6].set(True).at[1].set(True)
    out = segments.class_success(success, index)
    assert out["task/success_forward"] == 1.0 and out["task/envs_forward"] == 2
    assert out["task/success_lateral"] == 0.5 and out["task/success_turning"] == 0.0
    assert set(out) == {k.format(n) for n in segments.CLASSES for k in (segments.CLASS_SUCCESS, segments.CLASS_ENVS)}
