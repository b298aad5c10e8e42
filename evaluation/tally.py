"""What an episode scores, summed over its control steps; the same for C MuJoCo and MJX rollouts.

Per episode, over the steps it is alive, with each step's command the one of the segment it is in:

    progress        integral of the base's planar velocity (base frame) along the commanded planar direction [m]
    commanded       |v_cmd| x time: the distance the command asks for [m]
    heading_error   mean |yaw - held heading| over the steps that hold a heading [rad]
    yaw_turned      integral of the yaw rate over the steps that do not hold one (turning) [rad] ...
    yaw_commanded   ... and what the command asks for there, yaw rate x time [rad]
    drift           planar distance moved while the planar command is zero (standing) [m]

success = no fall, progress >= SUCCESS_FRACTION x commanded, yaw_turned within YAW_TOLERANCE x yaw_commanded of
it, heading_error <= HEADING_TOLERANCE and drift <= DRIFT_TOLERANCE, each where the command has that part: the
whole command must be tracked, not only its distance (the tolerances: envs/commands.py). Also RMS planar-velocity
and yaw-rate tracking errors, mean |torque| and the mechanical cost of transport sum(|tau . qdot|) dt / (m g
progress).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from envs.commands import missed_parts, step_sums
from envs.config import EnvConfig
from envs.observations import base_quantities
from evaluation.episodes import HEADING, Episode

GRAVITY = 9.81


MISSES = ("distance", "turn", "heading", "drift")  # the parts of a command an episode can fail to track


def misses(
    progress: float, commanded: float, turned: float, asked: float, heading_error: float, drift: float
) -> tuple[str, ...]:
    """The parts of MISSES an episode did not track (see the module docstring); empty when it tracked its whole
    command. A NaN heading error (no heading held) is never a miss."""
    missed = missed_parts(progress, commanded, turned, asked, heading_error, drift)
    return tuple(name for name, m in zip(MISSES, missed, strict=True) if m)


@dataclass
class EpisodeResult:
    """Outcome of one episode (see the module docstring for definitions)."""

    terrain: str
    level: int
    seed: int
    command: str
    split: str
    fell: bool
    progress: float
    commanded: float
    heading_error: float
    yaw_turned: float
    yaw_commanded: float
    drift: float
    success: bool
    duration_s: float
    lin_vel_error: float
    yaw_rate_error: float
    mean_abs_torque: float
    cost_of_transport: float


class Tally:
    """Per-episode sums over the control steps each episode is alive."""

    def __init__(self, cfg: EnvConfig, episodes: Sequence[Episode], mass: float) -> None:
        n, k_max = len(episodes), max(len(ep.segments) for ep in episodes)
        self.cfg, self.episodes, self.mass = cfg, list(episodes), mass
        # Each episode's segments, padded to k_max: start step, command [3], heading held.
        self.starts = np.full((n, k_max), np.iinfo(np.int64).max)
        self.commands = np.zeros((n, k_max, 3))
        self.hold = np.zeros((n, k_max), bool)
        for i, ep in enumerate(episodes):
            for k, seg in enumerate(ep.segments):
                self.starts[i, k] = round(seg.start * cfg.episode_steps)
                self.commands[i, k], self.hold[i, k] = seg.command, seg.hold_heading
        self.alive, self.fell = np.ones(n, bool), np.zeros(n, bool)
        keys = ("progress", "commanded", "lin_err2", "yaw_err2", "torque", "work", "steps")
        self.acc = {k: np.zeros(n) for k in (*keys, "heading_err", "held_steps", "yaw_turned", "yaw_commanded")}
        self.displacement = np.zeros((n, 2))  # while the planar command is zero [m]
        self.step = 0

    def command(self) -> tuple[np.ndarray, np.ndarray]:
        """Every episode's current segment command [E, 3] and whether it holds a heading [E]."""
        k = (self.step >= self.starts).sum(axis=1) - 1
        rows = np.arange(len(self.episodes))
        return self.commands[rows, k], self.hold[rows, k]

    def add(
        self,
        qpos: np.ndarray,
        qvel: np.ndarray,
        torques: np.ndarray,
        yaw_rate_cmd: np.ndarray,
        fell: np.ndarray,
        ended: np.ndarray,
    ) -> None:
        """One control step's state [E, ...] (`yaw_rate_cmd`: the yaw rate the policy was asked for, steered where a
        heading is held); episodes that fell or `ended` stop counting after this step."""
        base = base_quantities(np, qpos, qvel)
        cmd, hold = self.command()
        a, acc, dt = self.alive.astype(np.float64), self.acc, self.cfg.ctrl_dt
        yaw_rate, planar = base["ang_vel"][:, 2], qvel[:, 0:2]  # (free joint: world-frame linear velocity)
        sums = step_sums(np, base["lin_vel"], yaw_rate, base["yaw"], planar, cmd, hold, HEADING, a, dt)
        self.displacement += sums.pop("displacement")
        for k, v in sums.items():
            acc[k] += v
        acc["lin_err2"] += a * np.sum(np.square(base["lin_vel"][:, :2] - cmd[:, :2]), axis=1)
        acc["yaw_err2"] += a * np.square(base["ang_vel"][:, 2] - yaw_rate_cmd)
        acc["torque"] += a * np.mean(np.abs(torques), axis=1)
        acc["work"] += a * np.sum(np.abs(torques * qvel[:, 6:]), axis=1) * dt
        acc["steps"] += a
        self.fell |= self.alive & fell
        self.alive &= ~(fell | ended)
        self.step += 1

    def results(self) -> list[EpisodeResult]:
        return [self._result(i, ep) for i, ep in enumerate(self.episodes)]

    def _result(self, i: int, ep: Episode) -> EpisodeResult:
        acc = {k: float(v[i]) for k, v in self.acc.items()}
        steps = max(acc["steps"], 1.0)
        progress, commanded, fell = acc["progress"], acc["commanded"], bool(self.fell[i])
        heading_error = acc["heading_err"] / acc["held_steps"] if acc["held_steps"] else float("nan")
        drift = float(np.linalg.norm(self.displacement[i]))
        turned, asked = acc["yaw_turned"], acc["yaw_commanded"]
        tracked = not misses(progress, commanded, turned, asked, heading_error, drift)
        return EpisodeResult(
            terrain=ep.name,
            level=ep.level,
            seed=ep.seed,
            command=ep.command,
            split=ep.split,
            fell=fell,
            progress=progress,
            commanded=commanded,
            heading_error=heading_error,
            yaw_turned=turned,
            yaw_commanded=asked,
            drift=drift,
            success=bool(not fell and tracked),
            duration_s=acc["steps"] * self.cfg.ctrl_dt,
            lin_vel_error=float(np.sqrt(acc["lin_err2"] / steps)),
            yaw_rate_error=float(np.sqrt(acc["yaw_err2"] / steps)),
            mean_abs_torque=acc["torque"] / steps,
            cost_of_transport=acc["work"] / (self.mass * GRAVITY * progress) if progress > 0.05 else math.nan,
        )
