"""Student configs: beta schedules, the rollouts' terrain levels, invalid values."""

from __future__ import annotations

import dataclasses

import pytest

from common.errors import ConfigError
from envs import observations
from student.config import DaggerConfig, StudentNetworkConfig, StudentRun, beta, rollout_env_config, validate
from student.dagger import learning_rate
from tests.helpers import smoke_config


def test_bc_mode_never_lets_the_student_drive() -> None:
    d = DaggerConfig(mode="bc", iterations=5)
    assert [beta(d, i) for i in range(1, 6)] == [1.0] * 5
    d = DaggerConfig(beta_schedule="linear", iterations=5)
    assert [beta(d, i) for i in range(1, 6)] == [1.0, 0.75, 0.5, 0.25, 0.0]


def test_uniform_levels_cover_every_level_without_curriculum() -> None:
    cfg = smoke_config()
    uniform = rollout_env_config(cfg, DaggerConfig())
    assert uniform.terrain.max_init_level == cfg.terrain.num_levels - 1
    assert not uniform.curriculum.enabled
    assert observations.layout(uniform) == observations.layout(cfg)  # the teacher's inputs are unchanged
    assert rollout_env_config(cfg, DaggerConfig(levels="curriculum")) == cfg
    delayed = rollout_env_config(cfg, DaggerConfig(latency_s=(0.0, 0.02)))
    assert delayed.randomization.latency_s == (0.0, 0.02)
    assert observations.layout(delayed) == observations.layout(cfg)  # the delay is not observed
    turning = rollout_env_config(cfg, DaggerConfig(heading_prob=0.3))
    assert turning.commands == dataclasses.replace(cfg.commands, heading_prob=0.3)
    assert rollout_env_config(cfg, DaggerConfig(heading_prob=None)).commands == cfg.commands
    sidesteps = rollout_env_config(cfg, DaggerConfig(lateral_prob=0.3))
    assert sidesteps.commands == dataclasses.replace(cfg.commands, lateral_prob=0.3)
    hard = (0.0, 0.0, 0.0, 0.0, 0.4, 0.3, 0.3)
    stairs = rollout_env_config(cfg, DaggerConfig(terrain_proportions=hard))
    assert stairs == dataclasses.replace(uniform, terrain=dataclasses.replace(uniform.terrain, proportions=hard))


def test_learning_rate_decays_over_every_iterations_fit_to_its_final_fraction() -> None:
    assert learning_rate(DaggerConfig(), 10) == DaggerConfig().learning_rate  # constant by default
    d = DaggerConfig(iterations=3, learning_rate=1e-3, final_lr_fraction=0.1)
    schedule = learning_rate(d, 10)  # 3 fits x 10 steps
    rates = [float(schedule(i)) for i in (0, 15, 30, 40)]
    assert rates[0] == pytest.approx(1e-3)
    assert rates[1] == pytest.approx(0.55e-3)  # halfway: the cosine's midpoint
    assert rates[2] == pytest.approx(1e-4) and rates[3] == pytest.approx(1e-4)  # held at the floor


@pytest.mark.parametrize(
    "change, field",
    [
        ({"beta_p": 1.5}, "dagger.beta_p"),
        ({"mode": "x"}, "dagger.mode"),
        ({"levels": "hard"}, "dagger.levels"),
        ({"latency_s": (0.02, 0.0)}, "dagger.latency_s"),
        ({"heading_prob": 1.5}, "dagger.heading_prob"),
        ({"lateral_prob": -0.5}, "dagger.lateral_prob"),
        ({"terrain_proportions": (0.5, 0.5)}, "dagger.terrain_proportions"),
        ({"terrain_proportions": (0, 0, 0, 0, 1, 1, -1)}, "dagger.terrain_proportions"),
        ({"final_lr_fraction": 0.0}, "dagger.final_lr_fraction"),
    ],
)
def test_invalid_student_config_names_the_field(change: dict, field: str) -> None:
    bad = dataclasses.replace(StudentRun(), dagger=dataclasses.replace(DaggerConfig(), **change))
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        validate(bad)
    with pytest.raises(ConfigError, match="num_envs"):
        validate(dataclasses.replace(StudentRun(), num_envs=0))
    long = dataclasses.replace(StudentRun(), network=StudentNetworkConfig(history_len=2000))
    with pytest.raises(ConfigError, match="history_len"):
        validate(long, smoke_config())
    off_grid = dataclasses.replace(StudentRun(), dagger=DaggerConfig(latency_s=(0.0, 0.007)))
    with pytest.raises(ConfigError, match=r"dagger\.latency_s.*physics\.timestep"):
        validate(off_grid, smoke_config())


def test_auxiliary_targets_must_be_privileged_only_slices_or_state_targets() -> None:
    cfg = smoke_config()
    names = ("base_lin_vel", "foot_contact", "terrain_under_feet")
    ok = dataclasses.replace(StudentRun(), network=StudentNetworkConfig(aux_targets=names))
    assert validate(ok, cfg) == ok
    for names, message in ((("joint_pos",), "neither a privileged-only slice"), (("foot_contact",) * 2, "twice")):
        bad = dataclasses.replace(StudentRun(), network=StudentNetworkConfig(aux_targets=names))
        with pytest.raises(ConfigError, match=rf"network\.aux_targets.*{message}"):
            validate(bad, cfg)
    with pytest.raises(ConfigError, match=r"dagger\.aux_coef"):
        validate(dataclasses.replace(StudentRun(), dagger=DaggerConfig(aux_coef=-1.0)))
