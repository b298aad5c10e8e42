"""PPO training: learns on a tiny env, normalizer statistics, determinism, checkpoints, the CLI."""

from __future__ import annotations

import dataclasses
import json
import pathlib

import flax.serialization
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.training.acme import running_statistics, specs

import envs
from common import checkpoint as io
from common.errors import CheckpointError, ConfigError
from teacher import checkpoint, networks
from teacher.config import NetworkConfig, PPOConfig, TeacherRun, validate
from teacher.ppo import make_train, update_obs_stats
from tests.toy import ToyEnv


def toy_run(**ppo: float) -> TeacherRun:
    p = PPOConfig(unroll_length=16, num_epochs=4, num_minibatches=4, learning_rate=3e-3, entropy_coef=0.0, **ppo)
    net = NetworkConfig(encoder_hidden=(32,), latent_size=8, policy_hidden=(64,), critic_hidden=(64,), init_std=0.5)
    return TeacherRun(env=envs.smoke(), num_envs=64, ppo=p, network=net)


def train_toy(updates: int, seed: int = 0, **ppo: float) -> tuple:
    env = ToyEnv()
    init, update = make_train(env, toy_run(**ppo))
    ts, es = jax.jit(init)(jax.random.PRNGKey(seed))
    update = jax.jit(update)
    history = []
    for i in range(updates):
        ts, es, m = update(ts, es, jax.random.PRNGKey(1000 * seed + i))
        history.append(float(m["env/reward_per_step"]))
    return ts, history


def deterministic_mse(params: networks.TeacherParams) -> float:
    """Squared error of the policy's mean action on fresh toy episodes."""
    env = ToyEnv()
    states = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(123), 256))
    net = networks.make_network(toy_run().network, env.proprio_size, env.action_size)
    action, _ = checkpoint.make_inference(net)(params, states.obs["privileged"])
    return float(jnp.mean(jnp.square(action - states.info["target"])))


def test_a_fresh_train_state_has_no_weakly_typed_leaves() -> None:
    """A resumed run reads its state back from msgpack strongly typed: a weakly typed leaf in a fresh state makes
    the update's signature differ, so a resume missed the program JAX's persistent cache held from the run it
    resumed (the normalizer's std_eps did)."""
    init, _ = make_train(ToyEnv(), toy_run())
    ts, env_state = jax.eval_shape(init, jax.random.PRNGKey(0))
    leaves = jax.tree_util.tree_flatten_with_path((ts, env_state))[0]
    assert not [jax.tree_util.keystr(path) for path, x in leaves if x.weak_type]


def test_ppo_learns_the_toy_task() -> None:
    """Reward 1 - MSE(action, hidden target), the target visible only to the privileged encoder."""
    ts0, _ = train_toy(0)
    ts, history = train_toy(60)
    assert deterministic_mse(ts0.params) > 0.25  # E[target^2] = 1/3 for a policy that outputs ~0
    assert deterministic_mse(ts.params) < 0.08  # 60 updates of 1k steps; a 4x cut of the error
    assert np.mean(history[-5:]) > history[0] + 0.3


def test_same_seed_same_params_after_two_updates() -> None:
    a, _ = train_toy(2, seed=3)
    b, _ = train_toy(2, seed=3)
    c, _ = train_toy(2, seed=4)
    for x, y in zip(jax.tree.leaves(a.params), jax.tree.leaves(b.params)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert any(
        not np.array_equal(np.asarray(x), np.asarray(y))
        for x, y in zip(jax.tree.leaves(a.params.network), jax.tree.leaves(c.params.network))
    )


def test_normalizer_statistics() -> None:
    """The teacher's own statistics state, updated by brax's running_statistics through teacher/ppo.py's
    conversion, holds what brax's own state holds after the same updates, and normalizes with it."""
    rng = np.random.default_rng(0)
    x = rng.normal(3.0, 2.0, (4000, 5)).astype(np.float32)
    state = networks.init_obs_stats(5)
    brax_state = running_statistics.init_state(specs.Array((5,), jnp.float32))
    for chunk in np.split(x, 4):
        state = update_obs_stats(state, jnp.asarray(chunk), std_min_value=1e-3)
        brax_state = running_statistics.update(brax_state, jnp.asarray(chunk), std_min_value=1e-3)
    assert int(state.count.hi) == 0 and int(state.count.lo) == 4000
    for name in ("mean", "std", "summed_variance"):
        np.testing.assert_array_equal(np.asarray(getattr(state, name)), np.asarray(getattr(brax_state, name)))
    np.testing.assert_allclose(np.asarray(state.mean), x.mean(0), rtol=1e-4)
    np.testing.assert_allclose(np.asarray(state.std), x.std(0), rtol=1e-3)
    params = networks.TeacherParams(network={}, normalizer=state)
    z = np.asarray(networks.normalize(params, jnp.asarray(x)))
    np.testing.assert_allclose(z.mean(0), 0.0, atol=1e-3)
    assert np.abs(networks.normalize(params, jnp.full((1, 5), 1e6))).max() == 5.0  # clipped
    z_brax = running_statistics.normalize(jnp.asarray(x), brax_state)
    np.testing.assert_array_equal(z, np.asarray(jnp.clip(z_brax, -5.0, 5.0)))


def test_the_normalizer_state_is_saved_as_brax_saved_its_own() -> None:
    """Checkpoints written while the normalizer was brax's RunningStatisticsState restore into
    networks.ObsStats: the same fields in the same order, of the same dtypes and shapes."""
    ours = flax.serialization.to_state_dict(networks.init_obs_stats(5))
    brax_state = running_statistics.init_state(specs.Array((5,), jnp.float32))
    theirs = flax.serialization.to_state_dict(brax_state.replace(std_eps=jnp.zeros((), jnp.float32)))
    assert jax.tree_util.tree_structure(ours) == jax.tree_util.tree_structure(theirs)
    pytree_fields = [f.name for f in dataclasses.fields(brax_state) if f.metadata.get("pytree_node", True)]
    assert [f.name for f in dataclasses.fields(networks.ObsStats)] == pytree_fields  # (the flattening order)
    for a, b in zip(jax.tree.leaves(ours), jax.tree.leaves(theirs)):
        assert (a.shape, a.dtype) == (b.shape, b.dtype)
        np.testing.assert_array_equal(a, b)


def test_checkpoint_round_trip_gives_identical_actions(tmp_path: pathlib.Path) -> None:
    run = validate(
        dataclasses.replace(
            toy_run(), network=NetworkConfig(encoder_hidden=(16,), policy_hidden=(16,), critic_hidden=(16,))
        )
    )
    net, params = checkpoint.template(run)
    perturbed = jax.tree.map(
        lambda x: x + 0.01 * jnp.arange(x.size, dtype=x.dtype).reshape(x.shape) / x.size, params.network
    )
    params = params.replace(network=perturbed)
    path = checkpoint.save(tmp_path / "ckpt", run, params, {"note": 1.0})
    teacher = checkpoint.load_teacher(path)
    obs = jax.random.normal(jax.random.PRNGKey(0), (7, envs.observations.sizes(run.env)["privileged"]))
    expected, z = jax.jit(checkpoint.make_inference(net))(params, obs)
    np.testing.assert_array_equal(np.asarray(teacher.policy(obs)), np.asarray(expected))
    np.testing.assert_array_equal(np.asarray(teacher.latent(obs)), np.asarray(z))
    assert teacher.layout == envs.observations.layout_record(run.env)
    with pytest.raises(CheckpointError, match="already exists"):
        checkpoint.save(path, run, params, {})


def test_missing_and_corrupt_checkpoints_are_clear_errors(tmp_path: pathlib.Path) -> None:
    with pytest.raises(CheckpointError, match="no checkpoint at .*config.json"):
        checkpoint.load_teacher(tmp_path / "nope")
    run = validate(toy_run())
    _, params = checkpoint.template(run)
    path = checkpoint.save(tmp_path / "ckpt", run, params, {})
    data = (path / "params.msgpack").read_bytes()
    (path / "params.msgpack").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="params.msgpack is corrupt"):
        checkpoint.load_teacher(path)
    cfg = json.loads((path / "config.json").read_text())
    (path / "config.json").write_text(json.dumps({**cfg, "format_version": 99}))
    with pytest.raises(CheckpointError, match="format version 99"):
        checkpoint.load_teacher(path)
    (path / "config.json").unlink()
    with pytest.raises(CheckpointError, match="missing config.json"):
        checkpoint.load_teacher(path)
    # A resume file that does not match this version's state: the error names both causes and both ways out.
    template = {"step": np.zeros(3, np.float32)}
    with pytest.raises(CheckpointError, match="no resume.msgpack"):
        checkpoint.read_resume(path, template)
    (path / "resume.msgpack").write_bytes(flax.serialization.to_bytes({"other": np.zeros(2, np.float32)}))
    with pytest.raises(CheckpointError, match="corrupt, or was written by another version.*new run"):
        checkpoint.read_resume(path, template)


def test_invalid_ppo_config_names_the_field() -> None:
    bad = dataclasses.replace(TeacherRun(), num_envs=10, ppo=dataclasses.replace(PPOConfig(), num_minibatches=7))
    with pytest.raises(ConfigError, match="ppo.num_minibatches"):
        validate(bad)
    with pytest.raises(ConfigError, match="num_envs"):
        validate(dataclasses.replace(TeacherRun(), num_envs=0))


def test_smoke_shrinks_the_env_but_keeps_the_users_flags() -> None:
    """--smoke makes the maps and episodes small and keeps every --env.* choice, a set size included."""
    import tyro

    from teacher.config import smoke

    args = ["--env.rewards.tracking-sigma", "0.3", "--env.terrain.size", "4.0", "--env.physics.timestep", "0.01"]
    run = smoke(tyro.cli(TeacherRun, args=args))
    assert run.env.rewards.tracking_sigma == 0.3 and run.env.physics.timestep == 0.01
    assert run.env.terrain.size == 4.0  # set explicitly: kept
    assert run.env.terrain.cell == envs.smoke().terrain.cell and run.env.episode_s == envs.smoke().episode_s
    assert smoke(TeacherRun()).env == envs.smoke()  # no flags: the same small env as before


@pytest.mark.slow
def test_cli_smoke_trains_checkpoints(teacher_run_dir: pathlib.Path) -> None:
    """`train.py teacher --smoke` (the fixture runs it; tests/test_reliability.py's SIGKILL test resumes a copy
    of it with `train.py teacher --resume`)."""
    latest = io.latest(teacher_run_dir)
    assert latest is not None and latest.name == "checkpoint_000002"
    assert (teacher_run_dir / "metrics.csv").read_text().count("\n") == 3  # header + 2 updates
    teacher = checkpoint.load_teacher(latest)
    assert teacher.policy(jnp.zeros((1, 266))).shape == (1, 12)


def test_checkpoints_are_written_in_format_2_and_format_1_configs_upgrade(tmp_path: pathlib.Path) -> None:
    """Format 1 (the shipped checkpoints) kept the env count in ppo.num_envs and an unused eval_envs."""
    run = validate(dataclasses.replace(toy_run(), num_envs=12))
    _, params = checkpoint.template(run, shapes_only=False)
    path = checkpoint.save(tmp_path / "ckpt", run, params, {})
    config = json.loads((path / "config.json").read_text())
    assert config["format_version"] == 2 and config["run"]["num_envs"] == 12 and "num_envs" not in config["run"]["ppo"]
    old = {**config["run"], "ppo": {**config["run"]["ppo"], "num_envs": 12}, "eval_envs": 0}
    del old["num_envs"]
    (path / "config.json").write_text(json.dumps({**config, "format_version": 1, "run": old}))
    assert checkpoint.read_config(path)[0] == run


def test_init_from_takes_a_checkpoints_params_and_names_a_mismatch(dummy_teacher: pathlib.Path) -> None:
    """`--init-from` (fine-tuning) starts from a checkpoint's weights and statistics; another network or
    observation layout is a one-line error naming what differs."""
    from teacher.train import initial_params

    saved, _ = checkpoint.read_config(dummy_teacher)
    run = dataclasses.replace(saved, init_from=str(dummy_teacher))
    got, want = initial_params(run), checkpoint.load_teacher(dummy_teacher).params
    assert jax.tree.all(jax.tree.map(lambda a, b: bool(jnp.array_equal(a, b)), got, want))
    wider = dataclasses.replace(run, network=dataclasses.replace(run.network, latent_size=16))
    with pytest.raises(SystemExit, match=r"--init-from: .*network latent_size"):
        initial_params(wider)
    off_grid = dataclasses.replace(run, env=dataclasses.replace(run.env, height_scan_y=(-0.5, 0.5, 5)))
    with pytest.raises(SystemExit, match=r"--init-from: .*points not on it"):
        initial_params(off_grid)
    wider_scan = dataclasses.replace(run, env=dataclasses.replace(run.env, height_scan_x=(-1.0, 1.0, 21)))
    with pytest.raises(SystemExit, match=r"--init-from: .*points not on it .*--env.height-scan-x"):
        initial_params(wider_scan)
    with pytest.raises(SystemExit, match="--init-from: "):
        initial_params(dataclasses.replace(run, init_from=str(dummy_teacher.parent / "missing")))


def test_init_from_starts_at_its_own_learning_rate(dummy_teacher: pathlib.Path) -> None:
    """An --init-from run starts at init_from_lr (adaptive KL then raises it), not at ppo.learning_rate, whose
    first update moved the shipped teacher 12 nats of KL from its checkpoint; 0 or a fixed rate keep the
    config's rate."""
    from teacher.ppo import TrainState
    from teacher.train import fine_tuning_start

    saved, _ = checkpoint.read_config(dummy_teacher)
    params = checkpoint.load_teacher(dummy_teacher).params
    fresh = TrainState(params=None, opt_state=(), learning_rate=jnp.float32(1e-3), env_steps=0, updates=0)
    run = dataclasses.replace(saved, init_from=str(dummy_teacher))
    start = fine_tuning_start(fresh, params, run)
    assert start.params is params and float(start.learning_rate) == pytest.approx(1e-5)
    assert start.learning_rate.dtype == jnp.float32  # (a weakly typed leaf would miss the compiled update)
    for keep in (dataclasses.replace(run, init_from_lr=0.0), dataclasses.replace(run, ppo=dataclasses.replace(
            run.ppo, adaptive_lr=False))):  # fmt: skip
        assert float(fine_tuning_start(fresh, params, keep).learning_rate) == pytest.approx(1e-3)


def test_init_from_adds_an_observed_latency_with_zero_weights_and_its_known_statistics(
    dummy_teacher: pathlib.Path, tmp_path: pathlib.Path
) -> None:
    """`--init-from` into an env that observes its delay (randomization.observe_latency): the teacher gains the
    column with zero input rows, so it acts and values as before whatever the delay, keeps every statistic of
    its other columns, and the new column's are those of the configured delays (uniform over 0, 5, 10, 15, 20
    ms), counted as the rest (a count past 2**32, as a long run's)."""
    from envs import observations
    from teacher import transfer
    from teacher.train import initial_params

    saved, _ = checkpoint.read_config(dummy_teacher)
    dummy = checkpoint.load_teacher(dummy_teacher).params
    rng = np.random.default_rng(0)
    size = dummy.normalizer.mean.shape
    std = jnp.asarray(rng.uniform(0.5, 2.0, size), jnp.float32)
    hi, lo = 3, 7
    count = hi * 2.0**32 + lo
    normalizer = dummy.normalizer.replace(
        mean=jnp.asarray(rng.normal(size=size), jnp.float32),
        std=std,
        summed_variance=std**2 * count,
        count=networks.Count(hi=jnp.uint32(hi), lo=jnp.uint32(lo)),
    )
    source = checkpoint.save(tmp_path / "source", saved, dummy.replace(normalizer=normalizer), {"env_steps": 1})
    full = checkpoint.load_teacher(source)
    r = dataclasses.replace(saved.env.randomization, latency_s=(0.0, 0.02), observe_latency=True)
    seen = dataclasses.replace(saved.env, randomization=r)
    run = dataclasses.replace(saved, env=seen, init_from=str(source))
    loaded = initial_params(run)
    sizes = observations.sizes(seen)
    assert sizes["privileged"] == observations.sizes(saved.env)["privileged"] + 1
    stats, old = loaded.normalizer, full.params.normalizer
    np.testing.assert_allclose(
        [stats.mean[-1], stats.std[-1]], [0.01, np.std([0, 0.005, 0.01, 0.015, 0.02])], rtol=1e-5
    )
    for field in ("mean", "std", "summed_variance"):
        np.testing.assert_array_equal(getattr(stats, field)[:-1], getattr(old, field), err_msg=field)
    assert (int(stats.count.hi), int(stats.count.lo)) == (hi, lo)
    np.testing.assert_allclose(stats.summed_variance[-1], stats.std[-1] ** 2 * count, rtol=1e-5)

    obs = jnp.asarray(rng.normal(size=(8, sizes["privileged"] - 1)), jnp.float32)
    net = networks.make_network(saved.network, sizes["proprio"], 12)
    act = checkpoint.make_inference(net)
    value = lambda p, o: net.apply(p.network, networks.normalize(p, o), method=networks.ActorCritic.value)  # noqa: E731
    for delay in (0.0, 0.02):
        with_delay = jnp.concatenate([obs, jnp.full((8, 1), delay, jnp.float32)], axis=1)
        np.testing.assert_allclose(act(loaded, with_delay)[0], act(full.params, obs)[0], atol=1e-6)
        np.testing.assert_allclose(value(loaded, with_delay), value(full.params, obs), atol=1e-6)
    with pytest.raises(CheckpointError, match="only \\['latency'\\] may be added at the end"):
        transfer.subset_columns(seen, saved.env)  # a slice is never dropped


def test_init_from_a_wider_scan_cuts_the_teacher_to_the_points_it_keeps(dummy_teacher: pathlib.Path) -> None:
    """`--init-from` with a height scan of a subset of the checkpoint's points (teacher/transfer.py): the cut
    teacher gives the actions and values the full one gives with every dropped point at its running mean."""
    from envs import observations
    from teacher import transfer
    from teacher.train import initial_params

    saved, _ = checkpoint.read_config(dummy_teacher)
    full = checkpoint.load_teacher(dummy_teacher)
    stats = full.params.normalizer
    rng = np.random.default_rng(0)
    params = full.params.replace(  # (statistics of a trained teacher: neither mean 0 nor std 1)
        normalizer=stats.replace(mean=jnp.asarray(rng.normal(size=stats.mean.shape), jnp.float32),
                                 std=jnp.asarray(rng.uniform(0.5, 2.0, stats.std.shape), jnp.float32)))  # fmt: skip
    short = dataclasses.replace(saved.env, height_scan_x=(-0.3, 0.3, 7))
    columns = transfer.subset_columns(saved.env, short)
    sizes = observations.sizes(short)
    assert len(columns) == sizes["privileged"] == observations.sizes(saved.env)["privileged"] - (17 - 7) * 11
    cut = transfer.select_columns(params, columns, sizes["proprio"])

    obs = jnp.asarray(rng.normal(size=(8, len(columns))), jnp.float32)
    padded = jnp.broadcast_to(params.normalizer.mean, (8, params.normalizer.mean.shape[0])).at[:, columns].set(obs)
    net = networks.make_network(saved.network, sizes["proprio"], 12)
    act = checkpoint.make_inference(net)
    np.testing.assert_allclose(act(cut, obs)[0], act(params, padded)[0], atol=1e-5)
    value = lambda p, o: net.apply(p.network, networks.normalize(p, o), method=networks.ActorCritic.value)  # noqa: E731
    np.testing.assert_allclose(value(cut, obs), value(params, padded), atol=1e-5)

    run = dataclasses.replace(saved, env=short, init_from=str(dummy_teacher))
    loaded = initial_params(run)
    assert loaded.normalizer.mean.shape == (sizes["privileged"],)
    np.testing.assert_array_equal(loaded.normalizer.mean, full.params.normalizer.mean[columns])
    kernel = loaded.network["params"]["encoder"]["Dense_0"]["kernel"]
    assert kernel.shape[0] == sizes["privileged"] - sizes["proprio"]
