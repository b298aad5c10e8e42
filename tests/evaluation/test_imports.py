"""What the CPU suite's processes import: C MuJoCo and the policies' JAX, not MJX or brax. Each costs most of a
second per process (the main one and every worker `train.py eval` spawns), for nothing: the suite never runs MJX."""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).parents[2]
HEAVY = ("mujoco.mjx", "brax", "envs.go1_env")

# Run in a fresh interpreter (this one has imported everything): first what a worker does (import the runner, the
# module of its job function, build each shipped policy from its checkpoint and run it once), then what the main
# process of `train.py eval` does before it starts the workers (parse, load every policy's checkpoint).
PROBE = f"""
import json, sys
import numpy as np

HEAVY = {HEAVY!r}
found = {{}}

from evaluation.runner import POLICY_BATCH, _run_group_job
from envs import observations
from student.checkpoint import StudentEvalPolicy
from teacher.checkpoint import TeacherEvalPolicy

for cls, path in ((TeacherEvalPolicy, "teacher"), (StudentEvalPolicy, "student"), (StudentEvalPolicy, "bc")):
    policy = cls("checkpoints/" + path)
    run = policy.teacher.run if cls is TeacherEvalPolicy else policy.student.teacher_run
    sizes = observations.sizes(run.env)
    obs = {{k: np.zeros((POLICY_BATCH, sizes[k]), np.float32) for k in ("proprio", "privileged")}}
    assert np.asarray(policy(obs, np.ones(POLICY_BATCH, bool))).shape == (POLICY_BATCH, 12)
found["worker"] = [m for m in HEAVY if m in sys.modules]

import train

cfg = train.parse(["eval", "--policy", "checkpoints/teacher", "checkpoints/student", "checkpoints/bc"])
assert not train.compiles_mjx(cfg)
from evaluation import report
from evaluation.run import evaluate
from pipeline.policies import policy_factories

policy_factories(cfg.policy)
found["main"] = [m for m in HEAVY if m in sys.modules]
print(json.dumps(found))
"""


def test_the_cpu_suite_imports_neither_mjx_nor_brax() -> None:
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    found = json.loads(out.stdout.strip().splitlines()[-1])
    assert found == {"worker": [], "main": []}, found
