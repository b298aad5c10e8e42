"""Policies known only by their deploy contract: a user's `module:function` factory whose contract differs from
this env's (slice order, action scale, default pose) is adapted exactly, `train.py eval` scores it, and a bad
factory or contract is a one-line error."""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

import envs
from envs.contract import contract as env_contract
from evaluation.exported import ContractPolicy, ExportedPolicy
from pipeline.export import export
from teacher.checkpoint import load_teacher
from tests.helpers import train_main, twin_observations

CHECKPOINTS = pathlib.Path(__file__).parents[2] / "checkpoints"
# (v2/teacher: a policy from elsewhere is evaluated in the default env, whose height scan is that teacher's)
OURS = env_contract(envs.rough(), "privileged")
TEACHER = CHECKPOINTS / "v2" / "teacher"

# A user's module: the v2 teacher (its .npz and NumPy forward pass) dressed as a policy from another framework,
# which lists the observation slices in reverse order and drives joints with twice the action scale about a pose
# 0.1 rad off this env's. Its act undoes all three, so adapted to this env it must give the teacher's actions.
FOREIGN = """
import json, pathlib
import numpy as np
from evaluation.exported import numpy_forward

HERE = pathlib.Path(__file__).parent


def make():
    ours = json.loads((HERE / "teacher.npz.contract.json").read_text())
    w = dict(np.load(HERE / "teacher.npz"))
    slices = ours["observation"]["privileged"]
    pose_o = np.array(ours["default_pose_rad"])
    pose_t = pose_o + 0.1
    theirs = {**ours, "observation": {"privileged": slices[::-1]}, "default_pose_rad": pose_t.tolist(),
              "action": {**ours["action"], "scale": 0.5}}
    theirs.pop("env_config")
    at = np.cumsum([0] + [s["size"] for s in slices[::-1]])
    where = {s["name"]: np.arange(at[i], at[i + 1]) for i, s in enumerate(slices[::-1])}
    back = np.concatenate([where[s["name"]] for s in slices])  # their input -> this env's order
    at = np.cumsum([0] + [s["size"] for s in slices])
    ours_at = {s["name"]: slice(at[i], at[i + 1]) for i, s in enumerate(slices)}

    def act(x, first):
        x = x[:, back].copy()
        x[:, ours_at["joint_pos"]] += pose_t - pose_o  # measured relative to their pose
        x[:, ours_at["last_action"]] = (pose_t + 0.5 * x[:, ours_at["last_action"]] - pose_o) / 0.25
        return (pose_o + 0.25 * numpy_forward(w, x) - pose_t) / 0.5

    return theirs, act


def bad_joints():
    theirs, act = make()
    return {**theirs, "joints": theirs["joints"][::-1]}, act


def bad_output():
    theirs, _ = make()
    return theirs, lambda x, first: np.zeros((x.shape[0], 3))


def not_a_pair():
    return 42
"""


@pytest.fixture(scope="module")
def user_dir(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    d = tmp_path_factory.mktemp("user")
    export(TEACHER, d / "teacher.npz")
    (d / "my_policy.py").write_text(FOREIGN)
    return d


def test_a_foreign_contract_is_adapted_exactly(user_dir, monkeypatch) -> None:
    monkeypatch.chdir(user_dir)
    from evaluation.exported import load_factory

    contract, act = load_factory("my_policy:make")
    assert contract["action"]["scale"] == 0.5 and contract["observation"]["privileged"][0]["name"] == "joint_offset"
    recorded = twin_observations(load_teacher(TEACHER), steps=30)
    foreign = ContractPolicy(contract, act, OURS, "my_policy:make")
    reference = ExportedPolicy(user_dir / "teacher.npz", OURS)
    assert not foreign.adapter.same_action
    for t in range(len(recorded["proprio"])):
        obs = {k: v[t] for k, v in recorded.items()}
        first = np.full(obs["proprio"].shape[0], t == 0)
        np.testing.assert_allclose(foreign(obs, first), reference(obs, first), atol=1e-5, rtol=0)


def test_eval_scores_a_factory_and_names_what_is_wrong_with_a_bad_one(user_dir, monkeypatch) -> None:
    monkeypatch.chdir(user_dir)
    out = train_main("eval", "--policy", "my_policy:make", "--terrains", "flat", "--levels", "0", "--seeds", "1",
                     "--workers", "1", "--out-dir", str(user_dir / "eval"))  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    assert "my_policy:make" in out.stdout
    suite = json.loads((user_dir / "eval" / "suite.json").read_text())
    assert "my_policy:make" in json.dumps(suite)
    for spec, what in (
        ("no_such_module:make", "cannot load make from module no_such_module"),
        ("my_policy:missing", "cannot load missing"),
        ("my_policy:not_a_pair", "must return (contract, act)"),
        ("my_policy:bad_joints", "joint order"),
        ("my_policy:bad_output", "expected (2, 12) actions"),
    ):
        out = train_main("eval", "--policy", spec)
        assert out.returncode == 1 and what in out.stderr and "Traceback" not in out.stderr, (spec, out.stderr)
        assert out.stderr.count("\n") <= 1, out.stderr
