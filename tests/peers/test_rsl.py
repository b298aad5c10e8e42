"""rsl_rl on the project's env and teacher: the torch teacher gives the flax teacher's actions, rsl_rl's own
OnPolicyRunner (PPO) and DistillationRunner train on the env through the VecEnv adapter, and a policy exported by
rsl_rl's own ONNX exporter is scored by the CPU suite."""

from __future__ import annotations

import functools
import pathlib
import sys
import time

import jax.numpy as jnp
import numpy as np
import pytest
import torch

from envs import observations
from peers import rsl_teacher
from teacher.checkpoint import load_teacher
from tests.helpers import twin_observations

sys.path.insert(0, str(pathlib.Path(__file__).parents[2] / "benchmarks"))
import distillers  # noqa: E402

SHIPPED_TEACHER = pathlib.Path(__file__).parents[2] / "checkpoints" / "teacher"


def test_the_torch_teacher_gives_the_flax_teachers_actions() -> None:
    """The shipped teacher converted to rsl_rl's model interface: same actions on recorded observations (1e-5),
    and on observations far outside the statistics (the +-5 std clip)."""
    teacher = load_teacher(SHIPPED_TEACHER)
    recorded = twin_observations(teacher)["privileged"]
    obs = recorded.reshape(-1, recorded.shape[-1])
    wild = np.random.default_rng(0).normal(0.0, 20.0, obs[:64].shape).astype(np.float32)
    inputs = np.concatenate([obs, wild]).astype(np.float32)
    group = {"privileged": torch.zeros(1, inputs.shape[1])}
    cfg = {k: v for k, v in rsl_teacher.model_config(teacher).items() if k != "class_name"}
    model = rsl_teacher.TeacherModel(group, {"teacher": ["privileged"]}, "teacher", 12, **cfg)
    model.load_state_dict(rsl_teacher.state_dict(teacher))
    with torch.no_grad():
        got = model.act(torch.as_tensor(inputs)).numpy()
    want = np.asarray(teacher.policy(jnp.asarray(inputs)))
    assert np.abs(want).max() > 0.5  # real actions, not a network that outputs ~0
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)


@pytest.fixture(scope="module")
def vec_env():
    from peers.rsl_env import RslVecEnv
    from tests.helpers import smoke_config

    return RslVecEnv(smoke_config(), 8, seed=3)


def _flat(module: torch.nn.Module) -> torch.Tensor:
    return torch.cat([p.detach().flatten().clone() for p in module.parameters()])


@pytest.mark.slow
def test_the_adapter_steps_without_resetting_and_reports_time_outs(vec_env) -> None:
    first, again = vec_env.get_observations(), vec_env.get_observations()
    assert set(first.keys()) == {"policy", "privileged", "critic"} and first.batch_size == torch.Size([8])
    assert torch.equal(first["policy"], again["policy"])  # asking for observations changes nothing
    # "policy" is the noisy proprioception, "privileged" starts with the same slices noise-free.
    noise = (first["policy"] - first["privileged"][:, : first["policy"].shape[1]]).abs().numpy()
    assert np.all(noise <= observations.noise_scales(vec_env.env.cfg) + 1e-6) and noise.max() > 0
    assert torch.equal(first["critic"], first["privileged"])
    steps = torch.tensor([5, 0, 7, 3, 1, 9, 2, 4], dtype=torch.int32)
    vec_env.episode_length_buf = steps  # as rsl_rl's init_at_random_ep_len does
    obs, reward, done, extras = vec_env.step(torch.zeros(8, 12))
    assert torch.equal(vec_env.episode_length_buf, torch.where(done > 0, 0, steps + 1))
    assert reward.shape == done.shape == extras["time_outs"].shape == (8,) and extras["time_outs"].dtype == torch.bool
    assert torch.all(~extras["time_outs"] | (done > 0))  # a time-out ends an episode
    assert extras["final_obs"]["privileged"].shape == obs["privileged"].shape
    vec_env.episode_length_buf = torch.full((8,), vec_env.max_episode_length - 1, dtype=torch.int32)
    obs, _, done, extras = vec_env.step(torch.zeros(8, 12))
    assert torch.all(done > 0) and torch.all(extras["time_outs"] | (extras["log"]["/episode/fell"] > 0))
    assert torch.all(vec_env.episode_length_buf == 0)  # every env reset itself, each to a fresh episode


@pytest.mark.slow
def test_a_resumed_run_restarts_each_env_on_its_terrain_and_level(vec_env) -> None:
    """What benchmarks/rsl_ppo.py saves and restores between calls: the curriculum's state, env by env."""
    saved = vec_env.state
    try:
        types, levels = vec_env.terrain()
        assert types.shape == levels.shape == (8,)
        want_levels = torch.arange(8, dtype=torch.int32) % vec_env.env.cfg.terrain.num_levels
        vec_env.restart_on(types, want_levels, seed=5)
        got_types, got_levels = vec_env.terrain()
        assert torch.equal(got_types, types.to(got_types.dtype)) and torch.equal(got_levels, want_levels)
        assert torch.all(vec_env.episode_length_buf == 0)  # fresh episodes
        vec_env.step(torch.zeros(8, 12))  # and they step
    finally:
        vec_env.state = saved


@pytest.mark.slow
def test_rsl_rl_ppo_and_distillation_train_on_the_env(vec_env, dummy_teacher: pathlib.Path, tmp_path) -> None:
    """rsl_rl's own runners, unchanged: one PPO iteration, then two Distillation iterations (the student's input
    normalized) from the project's teacher (converted to an rsl_rl checkpoint and loaded the way rsl_rl loads an RL
    run's policy)."""
    from rsl_rl.runners import DistillationRunner, OnPolicyRunner

    from peers import rsl_runs

    ppo = OnPolicyRunner(vec_env, rsl_runs.ppo(num_steps_per_env=8), log_dir=None, device="cpu")
    before = _flat(ppo.alg.actor)
    ppo.learn(1)
    assert not torch.equal(before, _flat(ppo.alg.actor))

    # rsl_rl's own ONNX export of the PPO policy, with this env's contract beside it, through the deployment path:
    # the same actions as rsl_rl's inference policy (its normalizer folded in), then scored by the CPU suite.
    from envs.contract import contract as env_contract
    from evaluation.exported import ExportedPolicy
    from tests.helpers import smoke_config, train_main

    onnx_file = rsl_runs.export_onnx(ppo, smoke_config(), tmp_path / "rsl_ppo.onnx")
    obs = vec_env.get_observations()
    with torch.no_grad():
        want = ppo.get_inference_policy("cpu")(obs).numpy()
    exported = ExportedPolicy(onnx_file, env_contract(smoke_config(), "privileged"))
    got = exported({"proprio": obs["policy"].numpy(), "privileged": obs["privileged"].numpy()}, np.ones(8, bool))
    assert np.abs(want).max() > 0.05
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)
    out = train_main("eval", "--policy", str(onnx_file), "--levels", "0", "--seeds", "1", "--terrains", "flat",
                     "--workers", "1", "--out-dir", str(tmp_path / "eval_ppo"))  # fmt: skip
    assert out.returncode == 0 and "rsl_ppo.onnx" in out.stdout, out.stderr[-2000:]

    teacher = load_teacher(dummy_teacher)
    cfg = rsl_runs.distillation(teacher, "rnn", num_steps_per_env=15, obs_normalization=True)  # normalizer saved too
    runner = DistillationRunner(vec_env, cfg, log_dir=None, device="cpu")
    runner.load(str(rsl_teacher.convert(dummy_teacher, tmp_path / "teacher.pt")))
    student, teacher_weights = _flat(runner.alg.student), _flat(runner.alg.teacher)
    losses = []
    runner.iteration_callbacks.append(lambda r, it, loss, stats: losses.append(loss["behavior"]))
    times = rsl_runs.iteration_times(runner)  # what benchmarks/distillers.py reads its rollout rate from
    save = functools.partial(distillers.save_student, cfg["student"], runner, teacher.run)
    progress = distillers.RslProgress(save, tmp_path, "snap", time.perf_counter(), 8 * 15, every=1)
    runner.iteration_callbacks.append(progress)  # distillers.py --snapshot-every 1
    runner.learn(2)
    assert [s["name"] for s in progress.snapshots] == ["snap_at1", "snap_at2"]
    assert all((tmp_path / s["name"] / "student.pt").is_file() for s in progress.snapshots)
    rollout_s = [rollout for rollout, _ in times]
    assert len(losses) == 2 and all(np.isfinite(losses))
    assert len(times) == 2 and all(t > 0 for pair in times for t in pair)
    assert distillers.steady_rate(30, rollout_s) == 30 / rollout_s[1]
    assert not torch.equal(student, _flat(runner.alg.student))
    assert torch.equal(teacher_weights, _flat(runner.alg.teacher))  # the teacher only labels
    obs = vec_env.get_observations()
    with torch.no_grad():
        labels = runner.alg.teacher(obs).numpy()
    np.testing.assert_allclose(labels, np.asarray(teacher.policy(jnp.asarray(obs["privileged"].numpy()))), atol=1e-5)

    # The distilled student as a checkpoint the CPU suite scores: the same actions as rsl_rl's model, then a run.
    from peers.students import RslStudentPolicy, save_rsl_student

    path = save_rsl_student(tmp_path / "rsl_student", cfg["student"], runner.alg.get_policy(), teacher.run)
    model = runner.alg.get_policy()
    model.reset()
    with torch.no_grad():
        want = model(obs).numpy()
    arrays = {k: obs[k].numpy() for k in ("policy", "privileged")}
    got = RslStudentPolicy(path)({"proprio": arrays["policy"], "privileged": arrays["privileged"]}, np.ones(8, bool))
    np.testing.assert_allclose(got, want, atol=1e-6)
    out = train_main("eval", "--policy", str(path), "--levels", "0", "--seeds", "1", "--terrains", "flat",
                     "--workers", "1", "--out-dir", str(tmp_path / "eval"))  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    assert "rsl_student" in out.stdout and (tmp_path / "eval" / "suite.json").is_file()
    (path / "student.pt").write_bytes(b"not a torch file")
    out = train_main("eval", "--policy", str(path))
    assert out.returncode == 1 and "student.pt" in out.stderr and "Traceback" not in out.stderr, out.stderr
