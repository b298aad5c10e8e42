"""PPO fine-tuning of a distilled student (student/finetune.py, student/finetune_train.py): the smoke student of the
`distilled` fixture fine-tuned in this process, what the run writes and learns, and an exact resume."""

from __future__ import annotations

import json
import pathlib
import shutil

import jax
import numpy as np
import pytest

from common.errors import ConfigError
from student import checkpoint as student_ckpt
from student.config import FinetuneConfig, FinetuneRun, validate_finetune
from student.dagger import SCORE

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def finetuned(distilled: dict, tmp_path_factory: pytest.TempPathFactory) -> dict:
    from student import finetune_train

    run_dir = tmp_path_factory.mktemp("finetune") / "run"
    cfg = FinetuneRun(student=str(distilled["dir"] / "best"), run_dir=str(run_dir), smoke=True)
    best = finetune_train.run(cfg)
    rows = json.loads((run_dir / "rows.json").read_text())
    return {"cfg": cfg, "dir": run_dir, "best": best, "rows": rows}


def leaves(path: pathlib.Path) -> list[np.ndarray]:
    return [np.asarray(x) for x in jax.tree.leaves(student_ckpt.load_student(path).params)]


def test_every_scored_update_is_a_student_checkpoint(finetuned: dict, distilled: dict) -> None:
    run_dir, rows = finetuned["dir"], finetuned["rows"]
    assert [r["update"] for r in rows] == [0, 2, 4]  # the smoke preset: 4 updates scored every 2, and the start
    assert all(np.isfinite(r[SCORE]) for r in rows)
    assert all(np.isfinite(r["loss/bc"]) and np.isfinite(r["loss/value"]) for r in rows[1:])
    assert rows[1]["optim/actor_on"] == 1.0  # (critic_warmup 1: the actor learns from update 2 on)
    for name in ("update_0000", "update_0002", "update_0004", "best", "final"):
        student = student_ckpt.load_student(run_dir / name)  # loadable like any student, so `train.py eval` scores it
        assert student.kind == "student"
    # update 0 is the distilled student itself; the last one has moved away from it
    start = leaves(distilled["dir"] / "best")
    assert all(np.array_equal(a, b) for a, b in zip(start, leaves(run_dir / "update_0000")))
    assert not all(np.array_equal(a, b) for a, b in zip(start, leaves(run_dir / "final")))
    summary = json.loads((run_dir / "summary.json").read_text())
    picked = run_dir / f"update_{summary['best_update']:04d}" / "params.msgpack"  # best/ is the picked iterate
    assert (run_dir / "best" / "params.msgpack").read_bytes() == picked.read_bytes()
    assert summary["env_steps"] == 4 * 16 * 4  # the smoke preset: 4 updates x 16 steps x 4 envs
    metrics = json.loads((run_dir / "final" / "metrics.json").read_text())
    assert metrics["from"] == finetuned["cfg"].student


def test_a_resumed_run_ends_where_the_uninterrupted_one_did(finetuned: dict, tmp_path: pathlib.Path) -> None:
    from student import finetune_train

    run_dir = tmp_path / "run"
    shutil.copytree(finetuned["dir"], run_dir)
    for name in ("best", "final", "summary.json"):
        (shutil.rmtree if (run_dir / name).is_dir() else pathlib.Path.unlink)(run_dir / name)
    (run_dir / "LATEST").write_text("update_0002")  # as if the run had stopped after its second scored iterate
    cfg = FinetuneRun(student=finetuned["cfg"].student, run_dir=str(run_dir), smoke=True, resume=True)
    finetune_train.run(cfg)
    assert (run_dir / "stale" / "update_0004").is_dir()  # the old tail set aside, not overwritten
    again, before = leaves(run_dir / "final"), leaves(finetuned["dir"] / "final")
    assert all(np.array_equal(a, b) for a, b in zip(again, before))
    rows = json.loads((run_dir / "rows.json").read_text())
    assert [r["update"] for r in rows] == [0, 2, 4]
    strip = lambda r: {k: v for k, v in r.items() if k != "wall_clock_s"}  # noqa: E731
    assert [strip(r) for r in rows] == [strip(r) for r in finetuned["rows"]]  # the same scores and losses


def test_resume_refuses_a_changed_config(finetuned: dict, tmp_path: pathlib.Path) -> None:
    from student import finetune_train

    run_dir = tmp_path / "run"
    shutil.copytree(finetuned["dir"], run_dir)
    f = FinetuneConfig(bc_coef=0.5)
    cfg = FinetuneRun(student=finetuned["cfg"].student, run_dir=str(run_dir), smoke=True, resume=True, finetune=f)
    with pytest.raises(SystemExit, match="finetune.bc_coef"):
        finetune_train.run(cfg)


def test_a_new_run_refuses_a_used_directory(finetuned: dict) -> None:
    from student import finetune_train

    cfg = FinetuneRun(student=finetuned["cfg"].student, run_dir=str(finetuned["dir"]), smoke=True)
    with pytest.raises(SystemExit, match="--resume"):
        finetune_train.run(cfg)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"num_minibatches": 7}, "finetune.num_minibatches"),
        ({"min_std": 0.5}, "finetune.min_std"),
        ({"bc_coef": -1.0}, "finetune.bc_coef"),
        ({"updates": 0}, "finetune.updates"),
    ],
)
def test_bad_values_name_their_field(change: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        validate_finetune(FinetuneRun(num_envs=16, finetune=FinetuneConfig(**change)))


def test_the_update_rebuilds_the_windows_and_warms_up_the_critic_alone(distilled: dict) -> None:
    # The update never stores a window per step: it rebuilds each from the rollout's frames. Its policy ratio is
    # 1 at the first step only if those windows are the histories the actor saw, resets inside the rollout included.
    import envs
    from student.config import finetune_smoke, rollout_env_config
    from student.finetune import make_finetune
    from teacher import load_teacher

    student = student_ckpt.load_student(distilled["dir"] / "best")
    teacher = load_teacher(student.run.teacher)
    env = envs.Go1Env(rollout_env_config(teacher.run.env, student.run.dagger))
    net, _ = student_ckpt.template(student.run, student.teacher_run)
    cfg = finetune_smoke(FinetuneRun())  # the `finetuned` run's config: its update program comes from JAX's cache
    fns = make_finetune(env, teacher, net, student.run.network.history_len, cfg)
    ts, rs = jax.jit(fns.init)(student.params, jax.random.PRNGKey(0))
    collect = jax.jit(fns.collect)
    dones = 0.0
    for i in range(7):  # 7 x 16 steps: past the smoke env's 100-step episodes, and across rollout boundaries
        rs, out, segments = collect(ts.params, rs, jax.random.PRNGKey(i + 1))
        steps, n = out["mean"].shape[:2]
        t, e = np.meshgrid(np.arange(steps), np.arange(n), indexing="ij")
        mean = fns.actor_mean(ts.params.actor, segments, e.ravel(), t.ravel()).reshape(out["mean"].shape)
        np.testing.assert_allclose(mean, out["mean"], atol=1e-4)
        dones += float(out["done"].sum())
    assert dones > 0  # (the smoke env's 2 s episodes time out inside the rollouts: resets were covered)

    # one update of the critic's warm-up (the smoke preset: 1): the critic moves, the actor, its std and its Adam
    # state (step count included) stand still
    before = jax.device_get(ts)
    after, _, metrics = jax.jit(fns.update, donate_argnums=(0, 1))(ts, rs, jax.random.PRNGKey(9))  # (as the loop's)
    after = jax.device_get(after)
    assert float(metrics["optim/actor_on"]) == 0.0
    same = lambda a, b: all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))  # noqa: E731
    assert same(before.params.actor, after.params.actor) and same(before.params.log_std, after.params.log_std)
    assert same(before.opt_state[0], after.opt_state[0])
    assert not same(before.params.critic, after.params.critic)
