"""`train.py view`, headless: the keys move the command within the env's ranges, the walker's policy loop follows a
steered command (the shipped student walks, then turns), and without a display the command says so in one line."""

from __future__ import annotations

import pathlib

import numpy as np

import envs
from envs import observations
from evaluation.episodes import Episode
from evaluation.viewer import KEYS, STOP, Walker, steer
from pipeline.policies import policy_factories
from tests.helpers import train_main

STUDENT = str(pathlib.Path(__file__).parents[2] / "checkpoints" / "student")
UP, DOWN, PAGE_UP, LEFT, RIGHT = 265, 264, 266, 263, 262


def test_keys_step_the_command_within_the_env_ranges() -> None:
    limits = envs.rough().commands
    c = np.zeros(3, np.float32)
    for key, entry, sign in ((UP, 0, 1), (DOWN, 0, -1), (PAGE_UP, 1, 1), (LEFT, 2, 1), (RIGHT, 2, -1)):
        moved = steer(c, key, limits)
        assert moved[entry] == np.float32(sign * 0.1) and np.count_nonzero(moved) == 1
    assert set(KEYS) == {UP, DOWN, PAGE_UP, 267, LEFT, RIGHT}
    for _ in range(30):
        c = steer(c, UP, limits)
    assert c[0] == np.float32(limits.lin_vel_x[1])  # held at the range's end
    assert np.array_equal(steer(c, ord("A"), limits), c)  # the viewer's own keys change nothing
    assert not steer(c, STOP, limits).any()


def test_the_walker_follows_a_steered_command() -> None:
    cfg, factories = policy_factories((STUDENT,))
    walker = Walker(cfg, next(iter(factories.values())), Episode(0, 0, 0, "forward"), True, np.array([0.5, 0, 0]))
    yaw = lambda: float(observations.base_quantities(np, walker.twin.qpos, walker.twin.qvel)["yaw"][0])  # noqa: E731
    for _ in range(100):
        assert not walker.step()
    x_walked, yaw_before = walker.twin.qpos[0, 0], yaw()
    assert x_walked > 0.5 and abs(yaw_before) < 0.3
    command = walker.command
    for _ in range(5):
        command = steer(command, LEFT, cfg.commands)
    walker.set_command(command)
    for _ in range(100):
        assert not walker.step()
    assert walker.twin.command[0, 2] == np.float32(0.5) and yaw() - yaw_before > 0.6  # turned left, ~1 rad commanded
    assert walker.restarts == 0


def test_view_without_a_display_says_so_in_one_line(monkeypatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = train_main("view", "--policy", STUDENT, "--terrain", "flat", "--level", "0")
    assert out.returncode == 1 and "no display" in out.stderr + out.stdout and "--video" in out.stdout + out.stderr
    assert (out.stdout + out.stderr).strip().count("\n") == 0
    out = train_main("view", "--policy", STUDENT, "--level", "12")
    assert out.returncode == 1 and "--level 12 outside 0..9" in out.stderr
