"""The best-iterate rule."""

from __future__ import annotations

from student.report import best_iterate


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
