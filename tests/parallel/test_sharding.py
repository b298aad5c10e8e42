"""Data parallelism over devices (common/sharding.py) on 4 virtual CPU devices: PPO updates and a DAgger iteration
give the 1-device run's parameters (float rounding apart: the gradient sums' order changes), states saved on 4
devices resume on 1, a bad device count is a one-line error. (`train.py teacher --smoke --devices 4` on the MJX
env, then `--resume` on one device, was run by hand: ~80 s of compiling each, too long for CI.)"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).parents[2]
FOUR = {"XLA_FLAGS": (os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()}
# float32 rounding of sums taken in another order: a few 1e-7 after two updates. A wrong split (per-device
# shuffles, per-device normalizer statistics, per-device random streams) moves parameters by ~1e-3 and more.
TOLERANCE = 1e-5


@pytest.fixture(scope="module")
def four_devices() -> dict:
    """Both checks in one subprocess with 4 virtual CPU devices (one start-up, ~1.5 min on 2 cores)."""
    out = subprocess.run(
        [sys.executable, "-m", "tests.parallel.devices", "teacher", "student"], cwd=ROOT, env={**os.environ, **FOUR},
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_ppo_updates_are_the_same_on_1_and_4_devices(four_devices) -> None:
    r = four_devices["teacher"]
    assert r["shards"] == 4  # the env batch really is split
    assert r["obs_diff"] == 0.0  # every env's random stream is keyed by its global index
    assert r["params_diff"] < TOLERANCE and r["params_scale"] > 1.0, r
    assert r["resumed_diff"] < TOLERANCE, r  # a 4-device state saved, read back and continued on 1 device
    assert r["errors"][0] == "devices: 3 devices do not divide num_envs 64; use a multiple of 3 envs"
    assert r["errors"][1].startswith("devices: 5 asked for, 4 CPU device(s) here")
    assert r["errors"][2] == "4"  # 0: every device


@pytest.mark.slow
def test_a_dagger_iteration_is_the_same_on_1_and_4_devices(four_devices) -> None:
    r = four_devices["student"]
    assert r["shards"] == 4 and r["split"]  # the frame buffer's segments are split over the devices
    assert r["history_diff"] == 0.0 and r["frames_diff"] == 0.0  # the same rollouts, the same aggregated frames
    assert r["params_diff"] < TOLERANCE, r
    assert r["resumed_diff"] < TOLERANCE, r
    assert r["prioritized_diff"] < TOLERANCE, r  # prioritized draws: the same fit on 1 and 4 devices
    assert r["prioritized_moved"] > TOLERANCE, r  # (and not the uniform one)
