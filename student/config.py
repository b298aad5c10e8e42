"""Student configuration: frozen dataclasses, a docstring on every field, presets as functions."""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from typing import Literal

from common.errors import check, check_range
from common.sharding import Distributed
from envs import observations
from envs.config import EnvConfig, check_proportions

Mode = Literal["dagger", "bc"]
Levels = Literal["uniform", "curriculum"]
BetaSchedule = Literal["indicator", "exponential", "linear", "constant"]
FitDtype = Literal["auto", "float32", "bfloat16"]


@dataclass(frozen=True)
class StudentNetworkConfig:
    """Encoder over the proprio history -> latent estimate; policy head on [proprio, latent]."""

    encoder: Literal["tcn", "gru"] = "tcn"
    """`tcn`: Lee et al.'s temporal convolutions; `gru`: a GRU run over the same window every step (a recurrent
    student, as rsl_rl's, whose memory is the window: training, DAgger and evaluation keep one interface)."""
    history_len: int = 50
    """Proprio frames in the window (50 = 1 s at 50 Hz; up to 100 = 2 s, Lee et al.'s deployed length)."""
    channels: int = 128
    """Channels of every temporal conv layer. 32 underfits (after 15 DAgger iterations held-out loss 12.8, no
    higher than the training loss, 13.9); 128 reaches 10.3 and walks better (benchmarks/RESULTS.md)."""
    kernel: int = 5
    """Temporal kernel size (Lee et al.: 5)."""
    dilations: tuple[int, ...] = (1, 2, 4)
    """Dilation of each causal conv layer, each followed by a stride-2 conv (Lee et al.'s TCN)."""
    gru_hidden: int = 128
    """Hidden units of the GRU encoder (rsl_rl's recurrent student: 256 in one LSTM layer)."""
    head_from_teacher: bool = True
    """Initialise the policy head from the teacher's policy MLP (Lee et al. copy it)."""
    freeze_head: bool = False
    """Keep the head at the teacher's policy MLP and train only the encoder (RMA's second phase: the student
    learns to estimate the latent, the teacher's controller acts on it); needs head_from_teacher."""
    aux_targets: tuple[str, ...] = ()
    """Privileged observation slices the encoder also estimates beside the latent (e.g. base_lin_vel
    foot_contact: what a state estimator learns from proprioception, as in Ji et al. 2022's concurrent
    estimator), or state targets no observation holds (terrain_under_feet: the base's height above the ground
    under each foot); their estimates are extra outputs of the encoder's last layer that the head does not read,
    so they shape the encoder's features only. () trains on the latent alone."""


@dataclass(frozen=True)
class DaggerConfig:
    """DAgger (Ross et al. 2011) with the teacher as expert."""

    mode: Mode = "dagger"
    """`dagger` (the mixture drives) or `bc` (the teacher drives every rollout: behaviour cloning, same budget)."""
    rollout_length: int = 100
    """Steps per env per iteration; D_i holds num_envs * rollout_length labelled frames."""
    levels: Levels = "uniform"
    """Terrain levels of the rollouts: `uniform` keeps every env at a level drawn uniformly from all of them
    (curriculum off), so the student visits the hard terrain it is evaluated on; `curriculum` uses the
    teacher's (envs start at levels 0..max_init_level and move up as they succeed)."""
    iterations: int = 15
    """DAgger iterations N (the first is behaviour cloning when beta_1 = 1). 15 x 4096 envs x 100 steps = 6.1M
    env steps, 2.3% of the shipped teacher's 268.6M (two PPO runs); checkpoints/v2/student took 2.3 min alone on
    one H100 with compiling."""
    beta_schedule: BetaSchedule = "indicator"
    """`indicator` (beta_1 = 1, then 0), `exponential` (p^(i-1)), `linear` (1 -> 0 over the run), `constant`."""
    beta_p: float = 0.5
    """p of the exponential schedule, or the value of the constant one."""
    student_noise: float = 0.0
    """Std of Gaussian noise added to the student's action when it drives (exploration)."""
    latency_s: tuple[float, float] = (0.0, 0.0)
    """Action and observation delay of the rollouts, drawn per episode from the whole physics steps in
    [lo, hi] [s] (env randomization.latency_s; e.g. 0 0.02): the student learns to walk with a real robot's
    delays while the teacher labels what it sees. (0, 0) keeps the teacher env's own setting."""
    heading_prob: float | None = None
    """Share of the rollouts' commands that hold a heading rather than a constant yaw rate (env
    commands.heading_prob); None keeps the teacher env's (0.8). Lower gives the student more constant-yaw-rate
    turning to learn from; the teacher was trained on both modes over the same ranges, so its labels stay in
    distribution."""
    lateral_prob: float | None = None
    """Share of the rollouts' commands that are pure sidesteps (env commands.lateral_prob); None keeps the teacher
    env's (0). The teacher labels them in distribution: its own ranges hold every sidestep."""
    terrain_proportions: tuple[float, ...] = ()
    """Shares of the rollouts' envs on each terrain type (env terrain.proportions, in envs.terrain.TERRAIN_NAMES'
    order: flat, rough, slope, rough slope, stairs up, stairs down, obstacles), e.g. more stairs and obstacles
    where the students fall; () keeps the teacher env's. The teacher labels every type in distribution: it was
    trained on all of them."""
    priority: float = 0.0
    """alpha of disagreement-weighted fitting: minibatch frames are drawn from D with probability proportional to
    (d_f + 0.001 mean d)^alpha, d_f = ||a_student - a_teacher||^2 of the iterate that collected frame f (its own,
    noise-free action, whether or not it drove), so the fit dwells where the students went most wrong (prioritized
    replay's rule, without importance weights: the weighted loss is the point). 0 draws uniformly (DAgger's
    plain union); prioritized replay uses 0.6."""
    buffer_frames: int = 20_000_000
    """Capacity of the aggregation buffer in frames (a frame with its labels is ~0.4 KB)."""
    reservoir: bool = True
    """Beyond capacity keep a uniform sample of everything seen (reservoir sampling over rollout segments);
    False keeps the newest."""
    holdout_fraction: float = 0.05
    """Share of each iteration's envs (rounded up, at least one) whose frames are held out, never trained on."""
    num_epochs: float = 16.0
    """SGD steps per iteration = num_epochs * (frames of one iteration) / minibatch_size, sampled from all of D.
    The student underfits (training loss = held-out loss): 16 instead of 4 took the 6.1M-step student from 84.6%
    to 95.1% of the teacher's full-suite success (seed 0; seed 1: 89.1%; benchmarks/RESULTS.md)."""
    minibatch_size: int = 8192
    """Frames per SGD step."""
    learning_rate: float = 5e-4
    """Adam learning rate (Lee et al.'s student)."""
    final_lr_fraction: float = 1.0
    """Cosine decay of the learning rate over the run's SGD steps (all iterations) down to this fraction of
    learning_rate; 1 keeps it constant."""
    latent_coef: float = 1.0
    """lambda of the latent loss ||z_student - z_teacher||^2."""
    aux_coef: float = 1.0
    """Weight of the auxiliary loss ||y_student - y||^2 on network.aux_targets (unused without them)."""
    proximal_coef: float = 0.0
    """eta of the proximal term eta ||theta - theta_i||^2 (the regularized leader of FTRL); 0 = plain FTL."""
    max_grad_norm: float = 1.0
    """Global gradient-norm clip."""
    fit_dtype: FitDtype = "auto"
    """Compute dtype of the fit's forward and backward passes: `bfloat16` casts the weights and the standardized
    windows to it inside each SGD step (mixed precision: the weights, their gradients, Adam's moments and the
    loss stay float32). The rollouts, the scores, the held-out loss and the saved student are float32 either
    way. `auto`: bfloat16 on an accelerator (half an H100's fit time, students as good: benchmarks/RESULTS.md),
    float32 on a CPU (where XLA's bfloat16 matmuls are slower)."""
    eval_envs: int = 512
    """Envs of the held-out task rollout that scores every iterate (student alone, deterministic)."""
    eval_steps: int = 500
    """Steps of that rollout (10 s)."""
    score_batch: int = 9
    """Iterates scored together by one held-out task rollout, vmapped over their parameters (the same initial
    states and maps for each, so the scores are those of one rollout per iterate). An H100 steps 8 x 512 envs
    in 6 s where one 512-env rollout takes 2 s; a CPU gains nothing, so 1 is the CPU's best. Scores arrive
    every score_batch iterates (and at the end of the run). 9: the 17 rows of 15 iterations (pi_1..pi_16 and
    the teacher's bar) take two rollouts, not three (7 s less of an H100 run: benchmarks/RESULTS.md)."""
    regret_segments: int = 64
    """Held-out segments kept per iteration to fill the loss matrix L[i, j] (iterate j on D_i)."""


@dataclass(frozen=True)
class StudentRun:
    """One student distillation run."""

    teacher: str = "checkpoints/teacher"
    """Teacher checkpoint directory; the student uses its env config."""
    num_envs: int = 4096
    """Parallel envs of each DAgger rollout."""
    dagger: DaggerConfig = field(default_factory=DaggerConfig)
    network: StudentNetworkConfig = field(default_factory=StudentNetworkConfig)
    seed: int = 0
    """Seed of every random draw."""
    run_dir: str = "runs/student"
    """Where iterates, best/, final/, logs and the metrics CSV go."""
    resume: bool = False
    """Continue from run_dir's latest iterate (same config required)."""
    save_buffer_mb: float = 256.0
    """Save the aggregation buffer with each checkpoint when it is smaller than this (exact resume); larger
    buffers save only their metadata and a resumed run starts aggregating anew."""
    smoke: bool = False
    """A tiny preset that runs end to end on a CPU in 1-2 minutes (overrides sizes)."""
    devices: int = 1
    """Devices to split the rollouts' envs and the frame buffer over (0: every device, of every host); num_envs is
    the global count and must be a multiple of it. The same seed gives the same run on any device count (up to
    float rounding)."""
    distributed: Distributed = field(default_factory=Distributed)
    """Several hosts: one process each (see common/sharding.py)."""


def smoke(run: StudentRun) -> StudentRun:
    """Shrink to CPU scale: 4 envs, 2 iterations of 64 steps (more if --dagger.iterations is set), a short history
    and a small encoder; 256 frames per iteration, fit with 8 epochs at a larger learning rate (3e-3). The tests
    distil with this preset (tests/conftest.py), so on a CPU their runs share its compiled programs through JAX's
    cache: its shapes and constants are part of what they check, change them only with the tests."""
    iterations = 2 if run.dagger.iterations == DaggerConfig().iterations else run.dagger.iterations
    d = dataclasses.replace(
        run.dagger,
        rollout_length=64,
        iterations=iterations,
        buffer_frames=4096,
        minibatch_size=64,
        num_epochs=8.0,
        learning_rate=3e-3,
        eval_envs=4,
        eval_steps=20,
        score_batch=2,
        regret_segments=2,
        holdout_fraction=0.25,
    )
    n = dataclasses.replace(run.network, history_len=8, channels=16, dilations=(1, 2), gru_hidden=16)
    return dataclasses.replace(run, num_envs=4, dagger=d, network=n, smoke=False)


def beta(cfg: DaggerConfig, i: int) -> float:
    """beta_i for iteration i = 1..N."""
    if cfg.mode == "bc":
        return 1.0
    if cfg.beta_schedule == "indicator":
        return 1.0 if i == 1 else 0.0
    if cfg.beta_schedule == "exponential":
        return cfg.beta_p ** (i - 1)
    if cfg.beta_schedule == "linear":
        return 1.0 - (i - 1) / max(cfg.iterations - 1, 1)
    return cfg.beta_p


def validate(run: StudentRun, env: EnvConfig | None = None) -> StudentRun:
    """Raise ConfigError naming the first invalid field; the teacher's `env`, where given, bounds the history
    length and sets the latency's grid."""
    d, n = run.dagger, run.network
    episode_steps = env.episode_steps if env is not None else None
    for name, choices in (("mode", Mode), ("levels", Levels), ("beta_schedule", BetaSchedule), ("fit_dtype", FitDtype)):
        allowed = typing.get_args(choices)  # the CLI checks these; a config built in Python is checked here
        check(getattr(d, name) in allowed, f"dagger.{name}", f"must be one of {allowed}, got {getattr(d, name)!r}")
    check(0.0 <= d.beta_p <= 1.0, "dagger.beta_p", f"beta must be in [0, 1] (e.g. 0.5), got {d.beta_p}")
    check(run.num_envs >= 1, "num_envs", f"must be a positive integer, got {run.num_envs}")
    check(run.devices >= 0, "devices", f"must be >= 0 (0: every device), got {run.devices}")
    positive = ("rollout_length", "iterations", "minibatch_size", "eval_envs", "eval_steps", "score_batch")
    for name in positive:
        value = getattr(d, name)
        check(value >= 1, f"dagger.{name}", f"must be a positive integer, got {value}")
    check(d.num_epochs > 0, "dagger.num_epochs", f"must be > 0 (e.g. 4), got {d.num_epochs}")
    check(d.learning_rate > 0, "dagger.learning_rate", f"must be > 0 (e.g. 5e-4), got {d.learning_rate}")
    check(
        0 < d.final_lr_fraction <= 1,
        "dagger.final_lr_fraction",
        f"must be in (0, 1] (1: constant), got {d.final_lr_fraction}",
    )
    check(d.student_noise >= 0, "dagger.student_noise", f"must be >= 0, got {d.student_noise}")
    check(d.latent_coef >= 0 and d.proximal_coef >= 0, "dagger.latent_coef", "latent/proximal coefs must be >= 0")
    check(d.aux_coef >= 0, "dagger.aux_coef", f"must be >= 0 (e.g. 1.0), got {d.aux_coef}")
    check(d.priority >= 0, "dagger.priority", f"must be >= 0 (0: uniform; e.g. 0.5), got {d.priority}")
    check(0.0 < d.holdout_fraction < 1.0, "dagger.holdout_fraction", f"must be in (0, 1), got {d.holdout_fraction}")
    hold_envs = int(math.ceil(d.holdout_fraction * run.num_envs))
    train_envs = run.num_envs - hold_envs
    check(train_envs >= 1, "dagger.holdout_fraction", "leaves no env to train on; lower it or add envs")
    check(
        hold_envs >= 1,
        "dagger.holdout_fraction",
        "must hold out at least one env (e.g. 0.05): the held-out loss and the regret matrix are measured on it",
    )
    check(
        d.buffer_frames >= train_envs * d.rollout_length,
        "dagger.buffer_frames",
        f"must hold at least one iteration ({train_envs * d.rollout_length} frames), got {d.buffer_frames}",
    )
    check(n.history_len >= 1, "network.history_len", f"must be >= 1 (e.g. 50), got {n.history_len}")
    if episode_steps is not None:
        check(
            n.history_len <= episode_steps,
            "network.history_len",
            f"{n.history_len} frames is longer than an episode ({episode_steps} steps); e.g. 50",
        )
    check(n.channels >= 1 and n.kernel >= 1, "network.channels", "channels and kernel must be >= 1")
    check(all(x >= 1 for x in n.dilations), "network.dilations", f"must be >= 1, got {n.dilations}")
    check(n.encoder in ("tcn", "gru"), "network.encoder", f"must be tcn or gru, got {n.encoder!r}")
    check(n.gru_hidden >= 1, "network.gru_hidden", f"must be >= 1 (e.g. 128), got {n.gru_hidden}")
    check(
        n.head_from_teacher or not n.freeze_head,
        "network.freeze_head",
        "freezes the head at the teacher's policy MLP, so it needs network.head_from_teacher (drop one of them)",
    )
    check(run.save_buffer_mb >= 0, "save_buffer_mb", f"must be >= 0, got {run.save_buffer_mb}")
    check_range(d.latency_s, "dagger.latency_s")
    check(
        d.heading_prob is None or 0.0 <= d.heading_prob <= 1.0,
        "dagger.heading_prob",
        f"must be in [0, 1] (e.g. 0.5) or None (the teacher env's), got {d.heading_prob}",
    )
    if d.terrain_proportions:
        check_proportions(d.terrain_proportions, "dagger.terrain_proportions")
    check(
        d.lateral_prob is None or 0.0 <= d.lateral_prob <= 1.0,
        "dagger.lateral_prob",
        f"must be in [0, 1] (e.g. 0.3) or None (the teacher env's), got {d.lateral_prob}",
    )
    if env is not None:
        check_aux_targets(n.aux_targets, env)
        dt = env.physics.timestep
        steps = [x / dt for x in d.latency_s]
        check(
            min(steps) >= 0 and all(abs(x - round(x)) < 1e-6 for x in steps) and max(steps) <= env.substeps + 1e-6,
            "dagger.latency_s",
            f"must be whole multiples of the teacher env's physics.timestep={dt:g} s in [0, ctrl_dt={env.ctrl_dt:g}] "
            f"(e.g. 0 {2 * dt:g}), got {d.latency_s}",
        )
    return run


def check_aux_targets(names: tuple[str, ...], env: EnvConfig) -> None:
    """Each auxiliary target must be a privileged-only slice of the env's observation layout or a state target of
    the env (observations.STATE_TARGETS), named once."""
    layout = observations.layout(env)
    proprio = {name for name, _ in layout["proprio"]}
    allowed = [name for name, _ in layout["privileged"] if name not in proprio] + list(observations.STATE_TARGETS)
    for name in names:
        check(
            name in allowed,
            "network.aux_targets",
            f"{name!r} is neither a privileged-only slice nor a state target; one of {allowed}",
        )
    check(len(set(names)) == len(names), "network.aux_targets", f"names a target twice: {list(names)}")


def rollout_env_config(env: EnvConfig, d: DaggerConfig) -> EnvConfig:
    """The teacher's env as DAgger rolls it out: its terrain levels set by `d.levels`, its latency by
    `d.latency_s`, its heading and sidestep shares by `d.heading_prob` and `d.lateral_prob`, its terrain types'
    shares by `d.terrain_proportions` (nothing else differs, so the observations and the teacher's labels are those
    of training)."""
    if d.latency_s[1] > 0:
        env = dataclasses.replace(env, randomization=dataclasses.replace(env.randomization, latency_s=d.latency_s))
    if d.heading_prob is not None:
        env = dataclasses.replace(env, commands=dataclasses.replace(env.commands, heading_prob=d.heading_prob))
    if d.lateral_prob is not None:
        env = dataclasses.replace(env, commands=dataclasses.replace(env.commands, lateral_prob=d.lateral_prob))
    if d.terrain_proportions:
        env = dataclasses.replace(env, terrain=dataclasses.replace(env.terrain, proportions=d.terrain_proportions))
    if d.levels == "curriculum":
        return env
    terrain = dataclasses.replace(env.terrain, max_init_level=env.terrain.num_levels - 1)
    curriculum = dataclasses.replace(env.curriculum, enabled=False)
    return dataclasses.replace(env, terrain=terrain, curriculum=curriculum)


@dataclass(frozen=True)
class FinetuneConfig:
    """PPO on the student's own observations after distillation (DAgger -> RL), regularised toward the teacher.

    The actor is the distilled student (its encoder over the proprio history and its head) with a learned
    Gaussian std; the critic starts as the teacher's value function on the privileged observation (an
    asymmetric actor-critic, as rsl_rl's separate critic observations allow), and the teacher relabels every
    visited state so the loss keeps bc_coef ||mu_student - a_teacher||^2 beside PPO's. Discount, GAE lambda and
    reward scale are the teacher run's: the value function it starts from was fit under them."""

    updates: int = 60
    """PPO updates (each unroll_length steps of every env)."""
    unroll_length: int = 24
    """Steps per env per update (rsl_rl's legged default)."""
    num_epochs: int = 5
    """Passes over each update's batch."""
    num_minibatches: int = 4
    """Minibatches per epoch."""
    learning_rate: float = 1e-6
    """Initial Adam learning rate, then adapted by the KL as the teacher's PPO does (rsl_rl's rule). From the shipped
    student (64-env CPU run), the first actor update's KL was 2.39 at 1e-4, 240 times the target (the rule, acting per
    minibatch, then cut the rate to its floor within that update), 0.043 at 1e-5 and 0.022 at 1e-6, which is what
    every later update gives from any start (0.01-0.025, the rate at 1e-7-3.4e-7)."""
    desired_kl: float = 0.01
    """KL target of the learning-rate rule."""
    min_learning_rate: float = 1e-7
    """Floor of the adapted learning rate. The teacher's 1e-5 is too high here: Adam moves every weight by about the
    learning rate, so a distilled student's action means still moved KL 0.02 per update at 1e-5 (256-env CPU run,
    std 0.25), twice the target, with a quarter of the samples clipped."""
    init_std: float = 0.25
    """Initial std of the actor's Gaussian (the distilled student is deterministic). PPO's KL, and so the adaptive
    learning rate, scale with 1/std^2: at 0.1 the rate sat at its 1e-5 floor in a 256-env CPU run (KL 0.02-0.027
    per update). The shipped teacher ended its training at 0.34-0.58."""
    min_std: float = 0.02
    """Floor of the std."""
    clip_epsilon: float = 0.2
    """PPO ratio clip."""
    value_coef: float = 1.0
    """Weight of the value loss."""
    entropy_coef: float = 0.0
    """Weight of the entropy bonus (0: the std moves only with the policy gradient)."""
    bc_coef: float = 1.0
    """Weight of ||mu_student - a_teacher||^2 on the visited states (0: plain PPO from the student)."""
    critic_warmup: int = 5
    """First updates in which only the critic learns: it starts as the teacher's, whose policy it evaluated."""
    max_grad_norm: float = 1.0
    """Global gradient-norm clip."""
    eval_every: int = 10
    """Updates between scored iterates (held-out task rollout, as DAgger's iterates); update 0, the distilled
    student itself, is scored too, so best/ is never worse than what the run started from by that score."""
    eval_envs: int = 512
    """Envs of the held-out task rollout that scores iterates (DAgger's dagger.eval_envs)."""
    eval_steps: int = 500
    """Steps of that rollout (10 s)."""


@dataclass(frozen=True)
class FinetuneRun:
    """One PPO fine-tuning run of a distilled student."""

    student: str = "checkpoints/student"
    """Student checkpoint to start from (its teacher, env and network are used)."""
    teacher: str = ""
    """Teacher checkpoint that relabels and gives the critic its start ('': the student's own, as it recorded)."""
    num_envs: int = 4096
    """Parallel envs."""
    finetune: FinetuneConfig = field(default_factory=FinetuneConfig)
    seed: int = 0
    """Seed of every random draw."""
    run_dir: str = "runs/finetune"
    """Where update_<n>/ iterates (student checkpoints), best/, final/, metrics.csv and the resume state go."""
    resume: bool = False
    """Continue from run_dir's latest iterate (same config required)."""
    max_minutes: float = 0.0
    """Stop after this many minutes at the next scored iterate (0: no limit); continue with --resume."""
    smoke: bool = False
    """A tiny preset that runs end to end on a CPU in about a minute (overrides sizes)."""


def finetune_smoke(run: FinetuneRun) -> FinetuneRun:
    """CPU scale: 4 envs, 4 updates of 16 steps, scored every 2 updates on a 4-env, 20-step rollout."""
    f = dataclasses.replace(
        run.finetune, updates=4, unroll_length=16, num_minibatches=2, critic_warmup=1, eval_every=2, eval_envs=4,
        eval_steps=20,
    )  # fmt: skip
    return dataclasses.replace(run, num_envs=4, finetune=f, smoke=False)


def validate_finetune(run: FinetuneRun) -> FinetuneRun:
    """Raise ConfigError naming the first invalid field."""
    f = run.finetune
    for name in ("updates", "unroll_length", "num_epochs", "num_minibatches", "eval_every", "eval_envs", "eval_steps"):
        value = getattr(f, name)
        check(value >= 1, f"finetune.{name}", f"must be a positive integer, got {value}")
    check(run.num_envs >= 1, "num_envs", f"must be a positive integer, got {run.num_envs}")
    check(
        (run.num_envs * f.unroll_length) % f.num_minibatches == 0,
        "finetune.num_minibatches",
        f"must divide num_envs x unroll_length = {run.num_envs * f.unroll_length}, got {f.num_minibatches}",
    )
    for name in ("learning_rate", "desired_kl", "min_learning_rate", "init_std", "min_std", "clip_epsilon"):
        value = getattr(f, name)
        check(value > 0, f"finetune.{name}", f"must be > 0, got {value}")
    check(f.min_std <= f.init_std, "finetune.min_std", f"must be <= init_std ({f.init_std}), got {f.min_std}")
    check(f.max_grad_norm > 0, "finetune.max_grad_norm", f"must be > 0 (e.g. 1.0), got {f.max_grad_norm}")
    for name in ("value_coef", "entropy_coef", "bc_coef", "critic_warmup", "max_minutes"):
        value = getattr(run if name == "max_minutes" else f, name)
        check(value >= 0, f"finetune.{name}" if name != "max_minutes" else name, f"must be >= 0, got {value}")
    return run
