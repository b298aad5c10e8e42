"""brax's own trainers on the project's env: `ppo.train` with `wrap_for_brax_training` as its wrap_env_fn, and
`agents/bc` distilling the shipped teacher into brax's MLP student, each for two tiny iterations on the CPU."""

from __future__ import annotations

import dataclasses
import functools
import pathlib

import jax
import numpy as np
import pytest

import envs
from common.errors import ConfigError
from peers.brax_env import brax_shim, teacher_inference_fn, wrap_for_brax_training
from teacher.checkpoint import load_teacher
from tests.helpers import smoke_config

SHIPPED_TEACHER = pathlib.Path(__file__).parents[2] / "checkpoints" / "teacher"

pytestmark = pytest.mark.slow


def _leaves(tree) -> np.ndarray:
    return np.concatenate([np.ravel(x) for x in jax.tree.leaves(tree)])


def test_brax_ppo_trains_on_the_wrapped_env() -> None:
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo

    brax_shim()
    env = envs.Go1Env(smoke_config())
    seen: list[tuple[int, np.ndarray]] = []
    networks = functools.partial(
        ppo_networks.make_ppo_networks,
        policy_obs_key="privileged",
        value_obs_key="privileged",
        policy_hidden_layer_sizes=(32,),
        value_hidden_layer_sizes=(32,),
    )
    ppo.train(
        environment=env,
        num_timesteps=2 * 8 * 4 * 4,  # two training steps of 8 envs x 4 minibatches x 4 steps
        episode_length=env.cfg.episode_steps,
        wrap_env_fn=wrap_for_brax_training,
        num_envs=8,
        batch_size=8,
        num_minibatches=4,
        unroll_length=4,
        num_updates_per_batch=1,
        num_evals=0,
        network_factory=networks,
        policy_params_fn=lambda step, make_policy, params: seen.append((step, _leaves(params[1]))),
    )
    (step0, before), (step1, after) = seen
    assert (step0, step1) == (0, 256) and np.all(np.isfinite(after)) and not np.array_equal(before, after)
    with pytest.raises(ConfigError, match="action_repeat"):
        wrap_for_brax_training(env, episode_length=env.cfg.episode_steps, action_repeat=2)


def test_brax_bc_distils_the_teacher_into_a_blind_student(tmp_path: pathlib.Path) -> None:
    from brax.training.agents.bc import networks as bc_networks
    from brax.training.agents.bc import train as bc

    brax_shim()
    teacher = load_teacher(SHIPPED_TEACHER)
    env = envs.Go1Env(dataclasses.replace(smoke_config(), height_scan_x=teacher.run.env.height_scan_x))  # its scan
    networks = functools.partial(
        bc_networks.make_bc_networks, policy_obs_key="proprio", policy_hidden_layer_sizes=(64, 64)
    )
    make_policy, params, metrics = bc.train(
        demo_length=16,
        teacher_inference_fn=teacher_inference_fn(teacher),
        env=wrap_for_brax_training(env),
        num_envs=8,
        batch_size=32,
        epochs=8,
        dagger_steps=2,
        tanh_squash=False,
        scramble_time=10,
        network_factory=networks,
    )
    loss = np.asarray(metrics["actor_loss"])  # [dagger steps, epochs, minibatches]
    assert loss.shape == (2, 8, 4) and np.all(np.isfinite(loss))
    assert loss[0, -1].mean() < loss[0, 0].mean()  # fitting the first data set lowers its loss
    state = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 3))
    action, _ = make_policy(params)(state.obs, None)  # the student reads obs["proprio"] only
    assert action.shape == (3, 12)
    from peers.students import BraxBCPolicy, save_brax_student

    network = {"hidden_layer_sizes": [64, 64], "obs_key": "proprio", "tanh_squash": False}
    path = save_brax_student(tmp_path / "brax_bc", network, params, teacher.run)
    got = BraxBCPolicy(path)({k: np.asarray(v) for k, v in state.obs.items()}, np.ones(3, bool))
    np.testing.assert_allclose(got, np.asarray(action), atol=1e-6)
