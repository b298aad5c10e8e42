"""The envs package imports MJX on first use, and that first import, by whatever module, prints nothing."""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).parents[2]

PROBE = """
import sys

import envs

assert "mujoco.mjx" not in sys.modules, "import envs imported mujoco.mjx"
from brax.training.acme import running_statistics  # brax imports mujoco.mjx: the notice would come here
from envs import Go1Env
from mujoco import mjx

assert Go1Env is envs.Go1Env and isinstance(mjx.DisableBit.SENSOR, mjx.DisableBit)
print("done")
"""


def test_mjx_is_imported_on_first_use_and_silently() -> None:
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout == "done\n", out.stdout  # no "Failed to import warp" / "mujoco_warp"
