"""The best-iterate rule."""

from __future__ import annotations

from student.report import best_iterate, failed_classes


def test_best_iterate_has_the_fewest_falls_among_those_with_nearly_the_best_reward() -> None:
    rows = [
        {"iterate": 1, "task/reward_per_step": 0.0010, "task/falls_per_minute": 0.0},  # stands still: gated out
        {"iterate": 2, "task/reward_per_step": 0.0250, "task/falls_per_minute": 1.5},  # the best reward
        {"iterate": 3, "task/reward_per_step": 0.0246, "task/falls_per_minute": 1.1},  # within 2%, fewest falls
        {"iterate": 4, "task/reward_per_step": 0.0248, "task/falls_per_minute": 1.1},  # same falls, more reward
        {"iterate": 5, "task/reward_per_step": 0.0240, "task/falls_per_minute": 0.5},  # 4% below the best
    ]
    assert best_iterate(rows)["iterate"] == 4
    assert best_iterate(rows[:3])["iterate"] == 3
    assert best_iterate(rows[:2])["iterate"] == 2


def test_an_iterate_that_gives_up_a_command_class_the_teacher_tracks_is_not_picked() -> None:
    teacher = {"task/tracking_forward": 0.80, "task/share_forward": 0.5, "task/tracking_lateral": 0.70}
    teacher |= {"task/share_lateral": 0.3, "task/tracking_stand": 0.1, "task/share_stand": 0.001}
    good = {"task/tracking_forward": 0.78, "task/tracking_lateral": 0.62, "task/tracking_stand": 0.9}
    rows = [
        # the fewest falls and the best reward, but lateral tracking at 0.50 / 0.70 = 71% of the teacher's
        {
            "iterate": 1,
            "task/reward_per_step": 0.025,
            "task/falls_per_minute": 0.2,
            **good,
            "task/tracking_lateral": 0.5,
        },
        {"iterate": 2, "task/reward_per_step": 0.024, "task/falls_per_minute": 0.9, **good},
        # stand tracking far below the teacher's, but stand is 0.1% of the rollout's steps: not judged
        {
            "iterate": 3,
            "task/reward_per_step": 0.0245,
            "task/falls_per_minute": 0.4,
            **good,
            "task/tracking_stand": 0.0,
        },
    ]
    assert best_iterate(rows)["iterate"] == 1  # without the teacher's scores: the old rule
    assert failed_classes(rows[0], teacher) == ["lateral"]
    assert failed_classes(rows[2], teacher) == []
    assert best_iterate(rows, teacher)["iterate"] == 3
    # when every iterate fails a class, all compete again
    assert best_iterate(rows[:1], teacher)["iterate"] == 1


def test_command_classes_follow_the_suites_names() -> None:
    import jax.numpy as jnp

    from envs.commands import COMMAND_CLASSES, Command, command_class

    value = jnp.array(
        [[0.6, 0.0, 0.1], [-0.4, 0.1, 0.0], [0.1, 0.4, 0.0], [0.5, 0.0, 0.5], [0.0, 0.0, 0.05], [0, 0, 0.8]]
    )
    heading = jnp.array([True, True, True, False, False, True])
    cmd = Command(value=value, heading=jnp.zeros(6), heading_mode=heading)
    names = [COMMAND_CLASSES[int(k)] for k in command_class(cmd)]
    assert names == ["forward", "backward", "lateral", "turning", "stand", "stand"]
