"""DAgger end to end on the smoke env with a dummy teacher (random weights): the student imitates it."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import observations
from student import buffer as buffer_lib
from student import checkpoint as student_ckpt
from student import dagger, networks
from student.config import (
    DaggerConfig,
    StudentNetworkConfig,
    StudentRun,
    beta,
    rollout_env_config,
    smoke,
    validate,
)
from teacher import checkpoint as teacher_ckpt
from tests.conftest import DISTILL_ITERATIONS, distill_run, smoke_config

pytestmark = pytest.mark.slow


def resolved(teacher: pathlib.Path, run_dir: pathlib.Path) -> StudentRun:
    """The validated config of the `distilled` run (tests/conftest.py)."""
    return validate(smoke(distill_run(teacher, run_dir)))


def test_the_cli_run_writes_its_outputs(distilled: dict) -> None:
    files = {p.name for p in distilled["dir"].iterdir()}
    assert files >= {"best", "final", "metrics.csv", "summary.json", "resume.json", "dagger.png"}
    assert len(distilled["rows"]) == DISTILL_ITERATIONS + 1  # row 0 scores the initial student


def test_the_loops_programs_compile_once_before_it_starts(distilled: dict) -> None:
    # dagger._compile_loop compiles them up front (in parallel); a loop call that compiled again would mean the
    # shapes given to the up-front compile differ from the loop's, and the start-up saving is lost. (The CLI
    # run logs every compile, JAX_LOG_COMPILES=1; a program loaded from JAX's cache is logged the same way.)
    for name in ("init", "collect", "fit", "task_rollout", "split"):
        assert distilled["compiled"][name] == 1, (name, distilled["compiled"])
    rows = distilled["rows"]
    assert float(rows[0]["time/compile_s"]) > 0
    for r in rows[1:]:
        parts = sum(float(r[k]) for k in ("time/collect_s", "time/fit_s", "time/eval_s"))
        assert 0 < parts <= float(r["wall_clock_s"])


def test_loss_falls_and_the_student_changes(distilled: dict) -> None:
    rows = distilled["rows"][1:]  # row 0 scores the initial student
    held = [float(r["loss/heldout"]) for r in rows]
    on_policy = [float(r["loss/on_policy"]) for r in rows]
    assert held[-1] < 0.7 * on_policy[0], (on_policy, held)
    first = student_ckpt.load_student(distilled["dir"] / "iterate_001").params
    final = student_ckpt.load_student(distilled["dir"] / "final").params
    changed = [
        not np.array_equal(np.asarray(a), np.asarray(b))
        for a, b in zip(jax.tree.leaves(first.network), jax.tree.leaves(final.network))
    ]
    assert all(changed)


def test_teacher_is_bit_identical(distilled: dict, dummy_teacher: pathlib.Path) -> None:
    after = hashlib.sha256((dummy_teacher / "params.msgpack").read_bytes()).hexdigest()
    assert after == distilled["teacher_hash"]


def test_teacher_action_fraction_follows_beta(distilled: dict) -> None:
    rows = distilled["rows"][1:]
    fractions = [float(r["rollout/teacher_action_fraction"]) for r in rows]
    # exponential schedule, p = 0.3: beta = 1, 0.3, 0.09; 4 envs x 64 steps = 256 draws (sd <= 0.029)
    np.testing.assert_allclose(fractions, [1.0, 0.3, 0.09], atol=0.1)
    assert fractions[0] == 1.0


def test_best_iterate_has_the_fewest_falls_among_those_with_nearly_the_best_reward() -> None:
    rows = [
        {"iterate": 1, "task/reward_per_step": 0.0010, "task/falls_per_minute": 0.0},  # stands still: gated out
        {"iterate": 2, "task/reward_per_step": 0.0250, "task/falls_per_minute": 1.5},  # the best reward
        {"iterate": 3, "task/reward_per_step": 0.0246, "task/falls_per_minute": 1.1},  # within 2%, fewest falls
        {"iterate": 4, "task/reward_per_step": 0.0248, "task/falls_per_minute": 1.1},  # same falls, more reward
        {"iterate": 5, "task/reward_per_step": 0.0240, "task/falls_per_minute": 0.5},  # 4% below the best
    ]
    assert dagger.best_iterate(rows)["iterate"] == 4
    assert dagger.best_iterate(rows[:3])["iterate"] == 3
    assert dagger.best_iterate(rows[:2])["iterate"] == 2


def test_best_iterate_is_the_best_scored_one(distilled: dict) -> None:
    rows = distilled["rows"]
    floats = [{k: float(v) for k, v in r.items() if k.startswith("task/") or k == "iterate"} for r in rows]
    best = int(dagger.best_iterate(floats)["iterate"])
    assert all(r["task/falls_per_minute"] >= 0 for r in floats)
    assert distilled["summary"]["best_iterate"] == best
    best_params = (distilled["dir"] / "best" / "params.msgpack").read_bytes()
    assert best_params == (distilled["dir"] / f"iterate_{best:03d}" / "params.msgpack").read_bytes()
    summary = json.loads((distilled["dir"] / "summary.json").read_text())
    assert np.asarray(summary["loss_matrix"]).shape == (3, 4)  # D_1..D_3 x iterates 1..4
    assert (distilled["dir"] / "dagger.png").is_file()


def test_checkpoint_round_trip(distilled: dict) -> None:
    loaded = student_ckpt.load_student(distilled["dir"] / "final")
    history = jax.random.normal(jax.random.PRNGKey(0), (3, 8, 45))
    a1, z1 = loaded.apply(loaded.params, history)
    again = student_ckpt.load_student(distilled["dir"] / "final")
    a2, z2 = again.apply(again.params, history)
    np.testing.assert_array_equal(np.asarray(a1), np.asarray(a2))
    assert a1.shape == (3, 12) and z1.shape == (3, 8) and loaded.kind == "student"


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


def test_frozen_head_keeps_the_teachers_policy_and_trains_the_encoder(dummy_teacher: pathlib.Path) -> None:
    """network.freeze_head: fit moves the encoder only; the head stays bit-identical to the teacher's policy MLP."""
    run = resolved(dummy_teacher, pathlib.Path("unused"))
    run = validate(dataclasses.replace(run, network=dataclasses.replace(run.network, freeze_head=True)))
    teacher = teacher_ckpt.load_teacher(dummy_teacher)
    env = envs.Go1Env(teacher.run.env)
    fns = dagger.make_dagger(env, teacher, run)
    fs, _ = jax.jit(fns.init)(jax.random.PRNGKey(0))  # (eagerly, the env reset's ops run one by one: 30 s)
    h, steps, p = run.network.history_len, run.dagger.rollout_length, env.obs_sizes["proprio"]
    z_size = teacher.run.network.latent_size
    k = jax.random.split(jax.random.PRNGKey(1), 3)
    segs = buffer_lib.Segments(  # synthetic labels: the fit does not need the env
        frames=jax.random.normal(k[0], (4, h - 1 + steps, p)),
        episode_step=jnp.broadcast_to(jnp.arange(steps), (4, steps)),
        action=jax.random.normal(k[1], (4, steps, env.action_size)),
        latent=jax.random.normal(k[2], (4, steps, z_size)),
    )
    data = buffer_lib.add(buffer_lib.empty(8, h, steps, p, env.action_size, z_size), segs, k[0], True)
    fitted, _ = jax.jit(fns.fit)(fs, data, jax.random.PRNGKey(2))
    before, after = fs.params.network["params"], fitted.params.network["params"]
    for a, b in zip(jax.tree.leaves(teacher.params.network["params"]["policy"]), jax.tree.leaves(after["head"])):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    pairs = zip(jax.tree.leaves(before["encoder"]), jax.tree.leaves(after["encoder"]))
    assert all(not np.array_equal(a, b) for a, b in pairs)
    unfrozen = dataclasses.replace(run, network=dataclasses.replace(run.network, head_from_teacher=False))
    with pytest.raises(envs.ConfigError, match=r"network\.freeze_head"):
        validate(unfrozen)


def test_bc_mode_never_lets_the_student_drive() -> None:
    d = DaggerConfig(mode="bc", iterations=5)
    assert [beta(d, i) for i in range(1, 6)] == [1.0] * 5
    d = DaggerConfig(beta_schedule="linear", iterations=5)
    assert [beta(d, i) for i in range(1, 6)] == [1.0, 0.75, 0.5, 0.25, 0.0]


def test_uniform_levels_cover_every_level_without_curriculum() -> None:
    cfg = smoke_config()
    uniform = rollout_env_config(cfg, DaggerConfig())
    assert uniform.terrain.max_init_level == cfg.terrain.num_levels - 1
    assert not uniform.curriculum.enabled
    assert observations.layout(uniform) == observations.layout(cfg)  # the teacher's inputs are unchanged
    assert rollout_env_config(cfg, DaggerConfig(levels="curriculum")) == cfg


@pytest.mark.parametrize("schedule, allowed", [("indicator", True), ("linear", False)])
def test_resume_may_extend_a_run_except_under_the_linear_schedule(
    schedule: str, allowed: bool, tmp_path: pathlib.Path
) -> None:
    from envs import configio

    def cfg(n: int) -> StudentRun:
        return StudentRun(dagger=DaggerConfig(beta_schedule=schedule, iterations=n), run_dir=str(tmp_path))

    (tmp_path / "resume.json").write_text(json.dumps({"config": configio.to_dict(cfg(3)), "iteration": 2}))
    if allowed:  # passes the config check, then fails on this fake's missing resume state
        with pytest.raises(KeyError, match="buffer_saved"):
            dagger._resume(cfg(5), tmp_path, None, None, None, None, None)
    else:  # linear beta_i = 1 - (i - 1) / (N - 1): a new N would change the schedule mid-run
        with pytest.raises(SystemExit, match="dagger.iterations differ"):
            dagger._resume(cfg(5), tmp_path, None, None, None, None, None)


@pytest.mark.parametrize(
    "change, field",
    [
        ({"beta_p": 1.5}, "dagger.beta_p"),
        ({"num_envs": 0}, "dagger.num_envs"),
        ({"mode": "x"}, "dagger.mode"),
        ({"levels": "hard"}, "dagger.levels"),
    ],
)
def test_invalid_student_config_names_the_field(change: dict, field: str) -> None:
    bad = dataclasses.replace(StudentRun(), dagger=dataclasses.replace(DaggerConfig(), **change))
    with pytest.raises(envs.ConfigError, match=field.replace(".", r"\.")):
        validate(bad)
    long = dataclasses.replace(StudentRun(), network=StudentNetworkConfig(history_len=2000))
    with pytest.raises(envs.ConfigError, match="history_len"):
        validate(long, episode_steps=1000)
