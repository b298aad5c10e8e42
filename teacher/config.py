"""Teacher configuration: frozen dataclasses, a docstring on every field, presets as functions.

`validate(run)` checks every value a user can set before anything is compiled and names the fix.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import envs
from common.errors import check
from common.sharding import Distributed
from envs.config import EnvConfig


@dataclass(frozen=True)
class NetworkConfig:
    """Privileged encoder -> latent z; policy on [clean proprio, z]; critic on the whole privileged obs."""

    encoder_hidden: tuple[int, ...] = (256, 128)
    """Hidden layers of the privileged encoder."""
    latent_size: int = 32
    """Size of the latent z the student learns to reconstruct."""
    policy_hidden: tuple[int, ...] = (512, 256, 128)
    """Hidden layers of the policy MLP (legged_gym's)."""
    critic_hidden: tuple[int, ...] = (512, 256, 128)
    """Hidden layers of the critic MLP."""
    init_std: float = 1.0
    """Initial standard deviation of the Gaussian policy (state-independent, learned)."""
    min_std: float = 0.05
    """Floor on the policy's standard deviation."""


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters (legged_gym / rsl_rl defaults unless noted)."""

    unroll_length: int = 24
    """Env steps per env per update; the batch is num_envs * unroll_length."""
    num_epochs: int = 5
    """Passes over each batch."""
    num_minibatches: int = 4
    """Minibatches per epoch; must divide the batch."""
    learning_rate: float = 1e-3
    """Initial Adam learning rate."""
    adaptive_lr: bool = True
    """Scale the learning rate by 1/1.5 or 1.5 when the KL is above 2x or below 0.5x desired_kl (rsl_rl)."""
    desired_kl: float = 0.01
    """Target KL divergence per update for the adaptive learning rate."""
    discount: float = 0.99
    """Discount gamma per control step."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_epsilon: float = 0.2
    """PPO ratio clip."""
    value_clip: bool = True
    """Clip the value update like the policy ratio."""
    value_coef: float = 1.0
    """Weight of the value loss."""
    entropy_coef: float = 0.01
    """Weight of the entropy bonus."""
    max_grad_norm: float = 1.0
    """Global gradient-norm clip."""
    reward_scale: float = 1.0
    """Multiplier on env rewards."""


@dataclass(frozen=True)
class TeacherRun:
    """One teacher training run."""

    env: EnvConfig = field(default_factory=envs.rough)
    num_envs: int = 4096
    """Parallel envs."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    total_steps: int = 150_000_000
    """Env steps to train for (legged_gym's rough A1: 1500 iterations x 98,304 = 147M)."""
    max_minutes: float = 0.0
    """Stop (with a checkpoint) after this much wall-clock time; 0 = no limit."""
    seed: int = 0
    """Seed of every random draw."""
    run_dir: str = "runs/teacher"
    """Where checkpoints, logs and the metrics CSV go."""
    resume: bool = False
    """Continue from run_dir's latest checkpoint (same config required)."""
    init_from: str = ""
    """Start from this teacher checkpoint's weights and observation statistics instead of random ones
    (fine-tuning, e.g. on another command mix or with latency); the optimizer, envs and step count start
    fresh. Its network must match this run's, and its observation layout too, except that this run's height scan
    may sample a subset of its points (e.g. --env.height-scan-x -0.3 0.3 7 from the default -0.8 0.8 17)."""
    init_from_lr: float = 1e-5
    """Learning rate an --init-from run starts at (under ppo.adaptive_lr, which raises it within an update or two
    to where the KL is ppo.desired_kl; 0, or a fixed rate: ppo.learning_rate). A fresh Adam moves every weight by
    about the learning rate in its first steps: from the shipped teacher at 1e-3, the first update's KL was 12,
    and PPO spent hundreds of updates relearning what the checkpoint knew."""
    checkpoint_every: int = 50
    """Write a checkpoint every this many updates (and at the end)."""
    log_every: int = 5
    """Log metrics every this many updates."""
    smoke: bool = False
    """A tiny preset that runs end to end on a CPU in 1-2 minutes (overrides sizes)."""
    devices: int = 1
    """Devices to split the env batch over (0: every device, of every host); num_envs is the global count and
    must be a multiple of it. The same seed gives the same run on any device count (up to float rounding)."""
    distributed: Distributed = field(default_factory=Distributed)
    """Several hosts: one process each (see common/sharding.py)."""

    @property
    def batch_size(self) -> int:
        """Env steps per update."""
        return self.num_envs * self.ppo.unroll_length

    @property
    def num_updates(self) -> int:
        """Updates needed for total_steps."""
        return max(1, -(-self.total_steps // self.batch_size))


def smoke(run: TeacherRun) -> TeacherRun:
    """Shrink a run to CPU scale: 4 envs on small maps, 2 updates of 8 steps (more if --total-steps is set).

    The env keeps the run's own settings (`--env.*` flags) and only gets smaller maps and episodes."""
    ppo = dataclasses.replace(run.ppo, unroll_length=8, num_epochs=2, num_minibatches=2)
    net = dataclasses.replace(run.network, encoder_hidden=(32,), policy_hidden=(32, 32), critic_hidden=(32, 32))
    steps = 64 if run.total_steps == TeacherRun().total_steps else run.total_steps
    return dataclasses.replace(
        run,
        env=envs.smoke(run.env),
        num_envs=4,
        ppo=ppo,
        network=net,
        total_steps=steps,
        checkpoint_every=1,
        log_every=1,
        smoke=False,
    )


def validate(run: TeacherRun) -> TeacherRun:
    """Raise ConfigError naming the first invalid field."""
    envs.validate(run.env)
    p, n = run.ppo, run.network
    check(run.num_envs >= 1, "num_envs", f"must be a positive integer, got {run.num_envs}")
    for name in ("unroll_length", "num_epochs", "num_minibatches"):
        value = getattr(p, name)
        check(value >= 1, f"ppo.{name}", f"must be a positive integer, got {value}")
    check(
        run.batch_size % p.num_minibatches == 0,
        "ppo.num_minibatches",
        f"must divide the batch num_envs * unroll_length = {run.batch_size}; e.g. 4 divides it if num_envs is even, "
        f"got {p.num_minibatches}",
    )
    check(p.learning_rate > 0, "ppo.learning_rate", f"must be > 0 (e.g. 1e-3), got {p.learning_rate}")
    check(0 < p.discount <= 1, "ppo.discount", f"must be in (0, 1] (e.g. 0.99), got {p.discount}")
    check(0 <= p.gae_lambda <= 1, "ppo.gae_lambda", f"must be in [0, 1] (e.g. 0.95), got {p.gae_lambda}")
    check(p.clip_epsilon > 0, "ppo.clip_epsilon", f"must be > 0 (e.g. 0.2), got {p.clip_epsilon}")
    check(p.desired_kl > 0, "ppo.desired_kl", f"must be > 0 (e.g. 0.01), got {p.desired_kl}")
    check(run.init_from_lr >= 0, "init_from_lr", f"must be >= 0 (0: ppo.learning_rate), got {run.init_from_lr}")
    check(p.max_grad_norm > 0, "ppo.max_grad_norm", f"must be > 0 (e.g. 1.0), got {p.max_grad_norm}")
    check(n.latent_size >= 1, "network.latent_size", f"must be >= 1 (e.g. 32), got {n.latent_size}")
    for name in ("encoder_hidden", "policy_hidden", "critic_hidden"):
        sizes = getattr(n, name)
        check(all(s >= 1 for s in sizes), f"network.{name}", f"layer sizes must be >= 1, got {sizes}")
    check(n.init_std > 0 and n.min_std > 0, "network.init_std", "init_std and min_std must be > 0")
    check(run.total_steps >= 1, "total_steps", f"must be >= 1, got {run.total_steps}")
    check(run.checkpoint_every >= 1, "checkpoint_every", f"must be >= 1 (e.g. 50), got {run.checkpoint_every}")
    check(run.log_every >= 1, "log_every", f"must be >= 1 (e.g. 5), got {run.log_every}")
    check(run.max_minutes >= 0, "max_minutes", f"must be >= 0, got {run.max_minutes}")
    check(run.devices >= 0, "devices", f"must be >= 0 (0: every device), got {run.devices}")
    return run
