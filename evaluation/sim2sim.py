"""The sim-to-sim gap: the CPU evaluation's episodes rolled out again in MJX (on CPU), the simulator of training.

Each episode gets the same height map, randomized parameters, start pose and commands (with the same heading
hold, and the same change of command where its class has one) as in C MuJoCo (evaluation/runner.py), through
`Go1Env.reset_explicit`; observation noise and pushes follow the same distributions but come from JAX's RNG, so
single episodes differ and only statistics compare. The metrics are the same `Tally`. One difference of
bookkeeping: when an episode ends, the MJX env has already auto-reset, so its last step counts with the fresh
state's zero velocity (one step of `ctrl_dt` per episode).

A policy that succeeds here and fails in C MuJoCo exploits MJX (float32, few solver iterations, its own
height-field collision); `train.py eval --also-mjx` prints the difference per policy and terrain.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from envs import commands as commands_lib
from envs.config import EnvConfig
from envs.go1_env import Go1Env
from evaluation import episodes as episodes_lib
from evaluation.policy import Policy
from evaluation.tally import EpisodeResult, Tally


def mjx_config(cfg: EnvConfig, nominal: bool) -> EnvConfig:
    """The evaluation's env: nominal if asked, commands never resampled within an episode, and maps carried in
    the state (terrain.bank_size = 0: the episodes bring their own maps, which no bank holds)."""
    cfg = episodes_lib.nominal_config(cfg) if nominal else cfg
    return dataclasses.replace(
        cfg,
        commands=dataclasses.replace(cfg.commands, resample_s=2 * cfg.episode_s),
        terrain=dataclasses.replace(cfg.terrain, bank_size=0),
    )


class MjxSuite:
    """The episodes as one MJX batch: built and compiled once, then rolled out for each policy."""

    def __init__(self, cfg: EnvConfig, episodes: Sequence[episodes_lib.Episode], nominal: bool = False) -> None:
        self.cfg = mjx_config(cfg, nominal)
        self.episodes = list(episodes)
        self.env = Go1Env(self.cfg)
        heights = np.stack([episodes_lib.episode_map(self.cfg, ep) for ep in episodes])
        drs = [episodes_lib.episode_dr(self.cfg, ep, nominal) for ep in episodes]
        command = self.command(0)
        qpos = episodes_lib.start_qpos(self.cfg, episodes, heights, self.env.home_qpos)
        seeds = np.asarray([episodes_lib.identity_seed(ep, "mjx") for ep in episodes], np.uint32)
        keys = jax.vmap(jax.random.PRNGKey)(jnp.asarray(seeds))
        self._start = (
            keys,
            jnp.asarray(heights),
            jax.tree.map(lambda *x: jnp.stack(x), *drs),
            command,
            jnp.asarray(qpos, jnp.float32),
            jnp.asarray([max(ep.terrain, 0) for ep in episodes], jnp.int32),
            jnp.asarray([ep.level for ep in episodes], jnp.int32),
        )
        self._reset = jax.jit(jax.vmap(self.env.reset_explicit))
        self._step = jax.jit(jax.vmap(self.env.step))
        self.mass = float(self.env.mj_model.body_subtreemass[1])
        n_steps = self.cfg.episode_steps
        self.changes = {  # control step -> [E] bool: the episodes whose next segment starts then
            t: np.array(
                [
                    episodes_lib.segment_at(ep, t, n_steps) != episodes_lib.segment_at(ep, t - 1, n_steps)
                    for ep in self.episodes
                ]
            )
            for t in range(1, n_steps)
            if any(round(seg.start * n_steps) == t for ep in self.episodes for seg in ep.segments)
        }

    def command(self, step: int) -> commands_lib.Command:
        """Every episode's command at control step `step` (its segment's; heading mode where it holds one)."""
        parts = [
            episodes_lib.command_at(ep, episodes_lib.segment_at(ep, step, self.cfg.episode_steps))
            for ep in self.episodes
        ]
        held = np.array([np.isfinite(h) for _, h in parts])
        return commands_lib.Command(
            value=jnp.asarray(np.stack([c for c, _ in parts]), jnp.float32),
            heading=jnp.asarray(np.where(held, episodes_lib.HEADING, 0.0), jnp.float32),
            heading_mode=jnp.asarray(held),
        )

    def run(self, policy: Policy) -> list[EpisodeResult]:
        """Roll every episode out under `policy` (a batch of observations -> actions, as for the twin)."""
        state = self._reset(*self._start)
        tally = Tally(self.cfg, self.episodes, self.mass)
        first = np.ones(len(self.episodes), bool)
        for t in range(self.cfg.episode_steps):
            obs = {k: np.asarray(v) for k, v in state.obs.items()}
            actions = np.asarray(policy(obs, first), np.float32)
            first[:] = False
            asked = np.asarray(state.info["command"].value[:, 2])  # (the step steers the command for the next one)
            if t + 1 in self.changes:  # a segment begins next step: this step observes its command (as the twin)
                command = _where_rows(self.changes[t + 1], self.command(t + 1), state.info["command"])
                state = state.replace(info={**state.info, "command": command})
            state = self._step(state, jnp.asarray(actions))
            s = _host(state)
            tally.add(s["qpos"], s["qvel"], s["torques"], asked, s["fell"], s["done"])
            if not tally.alive.any():
                break
        return tally.results()


def _where_rows(rows: np.ndarray, new: commands_lib.Command, old: commands_lib.Command) -> commands_lib.Command:
    """`new` in the episodes where `rows` [E] is True, `old` elsewhere."""
    mask = jnp.asarray(rows)
    return jax.tree.map(lambda a, b: jnp.where(mask.reshape((-1,) + (1,) * (a.ndim - 1)), a, b), new, old)


def _host(state: Any) -> dict[str, np.ndarray]:
    """What the tally needs from a batched state, copied to the host in one transfer."""
    return jax.device_get(
        {
            "qpos": state.data.qpos,
            "qvel": state.data.qvel,
            "torques": state.data.actuator_force,
            "fell": state.metrics["episode/fell"] > 0,
            "done": state.done > 0,
        }
    )


def gap_rows(c_rows: list[dict[str, Any]], mjx_rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per policy and terrain (over all levels): success and progress in C MuJoCo and in MJX, and MJX - C."""
    out = []
    for policy in dict.fromkeys(r["policy"] for r in c_rows):
        for terrain in dict.fromkeys(r["terrain"] for r in c_rows):
            c = [r for r in c_rows if r["policy"] == policy and r["terrain"] == terrain]
            m = [r for r in mjx_rows if r["policy"] == policy and r["terrain"] == terrain]
            if not c or not m:
                continue
            row = {"policy": policy, "terrain": terrain, "episodes": sum(r["episodes"] for r in c)}
            for label, rows in (("c", c), ("mjx", m)):
                n = sum(r["episodes"] for r in rows)
                row[f"success_{label}"] = sum(r["success_rate"] * r["episodes"] for r in rows) / n
                row[f"falls_{label}"] = sum(r["falls"] for r in rows)
                row[f"progress_{label}"] = sum(r["progress_m"] * r["episodes"] for r in rows) / n
            row["success_gap"] = row["success_mjx"] - row["success_c"]
            row["progress_gap"] = row["progress_mjx"] - row["progress_c"]
            out.append(row)
    return out


def print_gap(rows: list[dict[str, Any]]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(
        "policy",
        "terrain",
        "n",
        "success C",
        "success MJX",
        "MJX - C",
        "falls C / MJX",
        "progress C / MJX [m]",
        title="Sim-to-sim gap (C MuJoCo vs MJX, same episodes)",
    )
    for r in rows:
        table.add_row(
            r["policy"],
            r["terrain"],
            str(r["episodes"]),
            f"{r['success_c']:.2f}",
            f"{r['success_mjx']:.2f}",
            f"{r['success_gap']:+.2f}",
            f"{r['falls_c']} / {r['falls_mjx']}",
            f"{r['progress_c']:.2f} / {r['progress_mjx']:.2f}",
        )
    Console(width=max(Console().width, 120)).print(table)
