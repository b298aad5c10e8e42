"""The pure DAgger pieces on the smoke env with the dummy teacher: rollout windows, the frozen head."""

from __future__ import annotations

import dataclasses
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from common.errors import ConfigError
from student import buffer as buffer_lib
from student import dagger, networks
from student.config import StudentRun, rollout_env_config, smoke, validate
from teacher import checkpoint as teacher_ckpt
from tests.helpers import distill_run

pytestmark = pytest.mark.slow


def resolved(teacher: pathlib.Path, run_dir: pathlib.Path) -> StudentRun:
    """The validated config of the `distilled` run (tests/conftest.py)."""
    return validate(smoke(distill_run(teacher, run_dir)))


def test_rollout_windows_are_the_histories_the_student_saw(dummy_teacher: pathlib.Path, tmp_path: pathlib.Path) -> None:
    run = resolved(dummy_teacher, tmp_path)
    teacher = teacher_ckpt.load_teacher(dummy_teacher)
    # The env (and so the programs) of the `distilled` run: its compiled init and collect come from JAX's cache.
    env = envs.Go1Env(rollout_env_config(teacher.run.env, run.dagger))
    fns = dagger.make_dagger(env, teacher, run)
    fs, rs = jax.jit(fns.init)(jax.random.PRNGKey(0))
    rs, segs, _ = jax.jit(fns.collect)(fs.params, rs, jax.random.PRNGKey(1), jnp.float32(0.5))
    h, steps = run.network.history_len, run.dagger.rollout_length
    assert (np.asarray(segs.episode_step) == 0).any(), "no episode ended inside the rollout"
    hist = segs.frames[:, :h]
    for t in range(steps):
        if t > 0:
            hist = networks.push_frame(hist, segs.frames[:, h - 1 + t], segs.episode_step[:, t] == 0)
        got = buffer_lib.windows(segs, jnp.arange(4), jnp.full(4, t), h)
        np.testing.assert_array_equal(np.asarray(got), np.asarray(hist))


def test_frames_carry_the_students_disagreement_and_priority_fits_draw_by_it(
    dummy_teacher: pathlib.Path, tmp_path: pathlib.Path
) -> None:
    """dagger.priority: collect stores, per frame, ||a_student - a_teacher||^2 of the iterate's own noise-free
    action on the window it saw (whether it or the teacher drove), and the fit then draws its minibatches by it."""
    run = resolved(dummy_teacher, tmp_path)
    run = dataclasses.replace(run, dagger=dataclasses.replace(run.dagger, student_noise=0.5))
    teacher = teacher_ckpt.load_teacher(dummy_teacher)
    env = envs.Go1Env(rollout_env_config(teacher.run.env, run.dagger))
    fns = dagger.make_dagger(env, teacher, run)
    fs, rs = jax.jit(fns.init)(jax.random.PRNGKey(0))
    _, segs, _ = jax.jit(fns.collect)(fs.params, rs, jax.random.PRNGKey(1), jnp.float32(0.5))
    apply = networks.make_apply(networks.make_network(run.network, teacher.run.network, env.action_size, env.cfg))
    h = run.network.history_len
    for t in (0, run.dagger.rollout_length - 1):
        a_own, _ = apply(fs.params, buffer_lib.windows(segs, jnp.arange(4), jnp.full(4, t), h))
        want = np.sum(np.square(np.asarray(a_own) - np.asarray(segs.action[:, t])), axis=-1)
        np.testing.assert_allclose(np.asarray(segs.priority[:, t]), want, rtol=1e-4, atol=1e-6)
    data = buffer_lib.add(
        buffer_lib.empty(8, h, run.dagger.rollout_length, env.obs_sizes["proprio"], env.action_size, fns.label_size),
        segs,
        jax.random.PRNGKey(2),
        True,
    )
    prioritized = dataclasses.replace(run, dagger=dataclasses.replace(run.dagger, priority=1.0))
    _, metrics = jax.jit(dagger.make_dagger(env, teacher, prioritized).fit)(fs, data, jax.random.PRNGKey(3))
    assert 0.0 < float(metrics["fit/priority_effective_share"]) < 1.0
    assert np.isfinite(float(metrics["loss/train"]))
    _, plain = jax.jit(fns.fit)(fs, data, jax.random.PRNGKey(3))
    assert "fit/priority_effective_share" not in plain


def synthetic_buffer(run: StudentRun, env: envs.Go1Env, z_size: int) -> buffer_lib.Buffer:
    """Four segments of random frames and labels: what a fit needs, without stepping the env."""
    h, steps, p = run.network.history_len, run.dagger.rollout_length, env.obs_sizes["proprio"]
    k = jax.random.split(jax.random.PRNGKey(1), 3)
    segs = buffer_lib.Segments(
        frames=jax.random.normal(k[0], (4, h - 1 + steps, p)),
        episode_step=jnp.broadcast_to(jnp.arange(steps), (4, steps)),
        action=jax.random.normal(k[1], (4, steps, env.action_size)),
        latent=jax.random.normal(k[2], (4, steps, z_size)),
        priority=jnp.ones((4, steps)),
    )
    return buffer_lib.add(buffer_lib.empty(8, h, steps, p, env.action_size, z_size), segs, k[0], True)


def test_a_bfloat16_fit_keeps_float32_weights_and_fits_as_float32_does(dummy_teacher: pathlib.Path) -> None:
    """dagger.fit_dtype=bfloat16: mixed precision inside the SGD steps only; the weights and Adam's state stay
    float32, they move, and the fit's loss is float32's to bfloat16's precision."""
    run = resolved(dummy_teacher, pathlib.Path("unused"))
    teacher = teacher_ckpt.load_teacher(dummy_teacher)
    env = envs.Go1Env(teacher.run.env)
    full = dataclasses.replace(run, dagger=dataclasses.replace(run.dagger, fit_dtype="float32"))
    fns = dagger.make_dagger(env, teacher, full)
    fs, _ = jax.jit(fns.init)(jax.random.PRNGKey(0))
    data = synthetic_buffer(run, env, teacher.run.network.latent_size)
    half = dataclasses.replace(run, dagger=dataclasses.replace(run.dagger, fit_dtype="bfloat16"))
    fitted, metrics = jax.jit(dagger.make_dagger(env, teacher, half).fit)(fs, data, jax.random.PRNGKey(2))
    _, want = jax.jit(fns.fit)(fs, data, jax.random.PRNGKey(2))
    leaves = jax.tree.leaves((fitted.params, fitted.opt_state))
    assert all(x.dtype == jnp.float32 for x in leaves if jnp.issubdtype(x.dtype, jnp.floating))
    pairs = zip(jax.tree.leaves(fs.params.network), jax.tree.leaves(fitted.params.network))
    assert all(not np.array_equal(a, b) for a, b in pairs)
    np.testing.assert_allclose(float(metrics["loss/train"]), float(want["loss/train"]), rtol=0.05)
    with pytest.raises(ConfigError, match=r"dagger\.fit_dtype"):
        validate(dataclasses.replace(run, dagger=dataclasses.replace(run.dagger, fit_dtype="float16")))
    # the default, auto: bfloat16 on an accelerator, float32 on a CPU (where bfloat16's matmuls are slower)
    assert run.dagger.fit_dtype == "auto"
    assert [dagger.fit_in_bfloat16("auto", b) for b in ("cpu", "gpu", "tpu")] == [False, True, True]
    assert not dagger.fit_in_bfloat16("float32", "gpu") and dagger.fit_in_bfloat16("bfloat16", "cpu")


def test_frozen_head_keeps_the_teachers_policy_and_trains_the_encoder(dummy_teacher: pathlib.Path) -> None:
    """network.freeze_head: fit moves the encoder only; the head stays bit-identical to the teacher's policy MLP."""
    run = resolved(dummy_teacher, pathlib.Path("unused"))
    run = validate(dataclasses.replace(run, network=dataclasses.replace(run.network, freeze_head=True)))
    teacher = teacher_ckpt.load_teacher(dummy_teacher)
    env = envs.Go1Env(teacher.run.env)
    fns = dagger.make_dagger(env, teacher, run)
    fs, _ = jax.jit(fns.init)(jax.random.PRNGKey(0))  # (eagerly, the env reset's ops run one by one: 30 s)
    data = synthetic_buffer(run, env, teacher.run.network.latent_size)
    fitted, _ = jax.jit(fns.fit)(fs, data, jax.random.PRNGKey(2))
    before, after = fs.params.network["params"], fitted.params.network["params"]
    for a, b in zip(jax.tree.leaves(teacher.params.network["params"]["policy"]), jax.tree.leaves(after["head"])):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    pairs = zip(jax.tree.leaves(before["encoder"]), jax.tree.leaves(after["encoder"]))
    assert all(not np.array_equal(a, b) for a, b in pairs)
    unfrozen = dataclasses.replace(run, network=dataclasses.replace(run.network, head_from_teacher=False))
    with pytest.raises(ConfigError, match=r"network\.freeze_head"):
        validate(unfrozen)


def test_auxiliary_targets_label_the_privileged_slices_beside_the_latent(dummy_teacher: pathlib.Path) -> None:
    """network.aux_targets: each frame's latent label ends with the visited state's privileged slices and state
    targets, the encoder estimates them after the latent, the head (the teacher's policy MLP) reads the latent
    alone, and fit scores and trains them."""
    run = resolved(dummy_teacher, pathlib.Path("unused"))
    names = ("base_lin_vel", "foot_contact", "terrain_under_feet")
    run = dataclasses.replace(run, network=dataclasses.replace(run.network, aux_targets=names))
    teacher = teacher_ckpt.load_teacher(dummy_teacher)
    run = validate(run, teacher.run.env)
    env = envs.Go1Env(rollout_env_config(teacher.run.env, run.dagger))
    fns = dagger.make_dagger(env, teacher, run)
    z_size = teacher.run.network.latent_size
    assert fns.label_size == z_size + 3 + 4 + 4
    fs, rs = jax.jit(fns.init)(jax.random.PRNGKey(0))
    _, segs, _ = jax.jit(fns.collect)(fs.params, rs, jax.random.PRNGKey(1), jnp.float32(0.0))
    privileged = np.asarray(rs.env.obs["privileged"])  # the state of each segment's first labelled step
    slices = [privileged[:, networks.observations.slice_of(env.cfg, "privileged", n)] for n in names[:2]]
    want = np.concatenate([*slices, np.asarray(jax.jit(lambda s: env.state_target(names[2], s))(rs.env))], -1)
    np.testing.assert_allclose(np.asarray(segs.latent[:, 0, z_size:]), want, atol=1e-6)
    z_teacher = teacher.policy_params(teacher.params, rs.env.obs["privileged"])[1]
    np.testing.assert_allclose(np.asarray(segs.latent[:, 0, :z_size]), np.asarray(z_teacher), atol=1e-6)
    h = run.network.history_len
    _, z_hat = networks.make_apply(networks.make_network(run.network, teacher.run.network, env.action_size, env.cfg))(
        fs.params, segs.frames[:, :h]
    )
    assert z_hat.shape == (4, fns.label_size)
    data = buffer_lib.add(
        buffer_lib.empty(8, h, run.dagger.rollout_length, env.obs_sizes["proprio"], env.action_size, fns.label_size),
        segs,
        jax.random.PRNGKey(2),
        True,
    )
    _, metrics = jax.jit(fns.fit)(fs, data, jax.random.PRNGKey(3))
    assert float(metrics["loss/train_aux"]) > 0.0
    total = metrics["loss/train_action"] + metrics["loss/train_latent"] + metrics["loss/train_aux"]
    np.testing.assert_allclose(float(metrics["loss/train"]), float(total), rtol=1e-5)
