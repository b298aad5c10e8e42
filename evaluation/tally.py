"""What an episode scores, summed over its control steps; the same for C MuJoCo and MJX rollouts.

Per episode: fell; progress = the integral of the base's planar velocity along the commanded direction [m];
commanded distance = |v_cmd| x the episode's duration; success = no fall and progress >= 80% of the commanded
distance; RMS planar-velocity and yaw-rate tracking errors; mean |torque|; mechanical cost of transport
sum(|tau . qdot|) dt / (m g progress).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from envs.config import EnvConfig
from envs.observations import base_quantities
from evaluation.episodes import COMMANDS, Episode

SUCCESS_FRACTION = 0.8
GRAVITY = 9.81


@dataclass
class EpisodeResult:
    """Outcome of one episode (see the module docstring for definitions)."""

    terrain: str
    level: int
    seed: int
    command: str
    fell: bool
    progress: float
    commanded: float
    success: bool
    duration_s: float
    lin_vel_error: float
    yaw_rate_error: float
    mean_abs_torque: float
    cost_of_transport: float


class Tally:
    """Per-episode sums over the control steps each episode is alive; the same for C MuJoCo and MJX rollouts."""

    def __init__(self, cfg: EnvConfig, episodes: Sequence[Episode], mass: float) -> None:
        n = len(episodes)
        self.cfg, self.episodes, self.mass = cfg, list(episodes), mass
        self.cmd = np.array([COMMANDS[ep.command] for ep in episodes], np.float32)
        self.direction = self.cmd[:, :2] / np.maximum(np.linalg.norm(self.cmd[:, :2], axis=1, keepdims=True), 1e-9)
        self.alive, self.fell = np.ones(n, bool), np.zeros(n, bool)
        self.acc = {k: np.zeros(n) for k in ("progress", "lin_err2", "yaw_err2", "torque", "work", "steps")}

    def add(
        self,
        qpos: np.ndarray,
        qvel: np.ndarray,
        torques: np.ndarray,
        yaw_rate_cmd: np.ndarray,
        fell: np.ndarray,
        ended: np.ndarray,
    ) -> None:
        """One control step's state [E, ...]; episodes that fell or `ended` stop counting after this step."""
        base = base_quantities(np, qpos, qvel)
        a, acc, dt = self.alive.astype(np.float64), self.acc, self.cfg.ctrl_dt
        acc["progress"] += a * np.sum(base["lin_vel"][:, :2] * self.direction, axis=1) * dt
        acc["lin_err2"] += a * np.sum(np.square(base["lin_vel"][:, :2] - self.cmd[:, :2]), axis=1)
        acc["yaw_err2"] += a * np.square(base["ang_vel"][:, 2] - yaw_rate_cmd)
        acc["torque"] += a * np.mean(np.abs(torques), axis=1)
        acc["work"] += a * np.sum(np.abs(torques * qvel[:, 6:]), axis=1) * dt
        acc["steps"] += a
        self.fell |= self.alive & fell
        self.alive &= ~(fell | ended)

    def results(self) -> list[EpisodeResult]:
        return [self._result(i, ep) for i, ep in enumerate(self.episodes)]

    def _result(self, i: int, ep: Episode) -> EpisodeResult:
        acc = {k: float(v[i]) for k, v in self.acc.items()}
        steps = max(acc["steps"], 1.0)
        duration = acc["steps"] * self.cfg.ctrl_dt
        commanded = float(np.linalg.norm(COMMANDS[ep.command][:2])) * duration
        progress, fell = acc["progress"], bool(self.fell[i])
        return EpisodeResult(
            terrain=ep.name,
            level=ep.level,
            seed=ep.seed,
            command=ep.command,
            fell=fell,
            progress=progress,
            commanded=commanded,
            success=bool(not fell and progress >= SUCCESS_FRACTION * commanded),
            duration_s=duration,
            lin_vel_error=float(np.sqrt(acc["lin_err2"] / steps)),
            yaw_rate_error=float(np.sqrt(acc["yaw_err2"] / steps)),
            mean_abs_torque=acc["torque"] / steps,
            cost_of_transport=acc["work"] / (self.mass * GRAVITY * progress) if progress > 0.05 else float("nan"),
        )
