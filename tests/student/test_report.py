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
    teacher = {"task/success_forward": 0.90, "task/envs_forward": 85, "task/success_lateral": 0.90}
    teacher |= {"task/envs_lateral": 85, "task/success_stand": 1.0, "task/envs_stand": 8}
    good = {"task/success_forward": 0.88, "task/success_lateral": 0.80, "task/success_stand": 1.0}
    rows = [
        # the fewest falls and the best reward, but 0.60 of the sidesteps passed: 67% of the teacher's 0.90
        {
            "iterate": 1,
            "task/reward_per_step": 0.025,
            "task/falls_per_minute": 0.2,
            **good,
            "task/success_lateral": 0.60,
        },
        {"iterate": 2, "task/reward_per_step": 0.024, "task/falls_per_minute": 0.9, **good},
        # no stand episode passed, but only 8 envs stood: not judged
        {
            "iterate": 3,
            "task/reward_per_step": 0.0245,
            "task/falls_per_minute": 0.4,
            **good,
            "task/success_stand": 0.0,
        },
    ]
    assert best_iterate(rows)["iterate"] == 1  # without the teacher's scores: falls and reward alone
    assert failed_classes(rows[0], teacher) == ["lateral"]
    assert failed_classes(rows[1], teacher) == [] == failed_classes(rows[2], teacher)  # 0.80 >= 0.75 x 0.90
    assert best_iterate(rows, teacher)["iterate"] == 3
    # when every iterate fails a class, those that fail the fewest compete
    assert best_iterate(rows[:1], teacher)["iterate"] == 1
    worse = {**rows[0], "iterate": 4, "task/falls_per_minute": 0.1, "task/success_forward": 0.5}  # and forward
    assert failed_classes(worse, teacher) == ["forward", "lateral"]
    assert best_iterate([rows[0], worse], teacher)["iterate"] == 1
