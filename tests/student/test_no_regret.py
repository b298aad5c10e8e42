"""No-regret functions on hand-computed examples."""

from __future__ import annotations

import numpy as np

from student import no_regret

# Two experts and an adversary that always punishes the current leader:
#   round 1: l = [0.5, 0]  FTL has no data, plays 0 -> 0.5
#   round 2: l = [0, 1]    cumulative before [0.5, 0]: plays 1 -> 1
#   round 3: l = [1, 0]    cumulative before [0.5, 1]: plays 0 -> 1
#   round 4: l = [0, 1]    cumulative before [1.5, 1]: plays 1 -> 1
# learner cumulative 0.5, 1.5, 2.5, 3.5; best fixed expert: min(cumsum) = 0, 0.5, 1, 1.5
ADVERSARY = np.array([[0.5, 0.0], [0.0, 1.0], [1.0, 0.0], [0.0, 1.0]])


def test_follow_the_leader_against_the_alternating_adversary() -> None:
    out = no_regret.follow_the_leader(ADVERSARY)
    np.testing.assert_array_equal(out["choices"], [0, 1, 0, 1])
    np.testing.assert_allclose(out["learner_loss"], [0.5, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(out["cumulative_regret"], [0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(out["average_regret"], [0.5, 0.5, 0.5, 0.5])  # linear regret: FTL's weakness


def test_follow_the_leader_ties_go_to_the_lowest_index() -> None:
    out = no_regret.follow_the_leader(np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 5.0], [1.0, 0.0, 0.0]]))
    # before round 2: [1, 1, 0] -> 2; before round 3: [1, 1, 5] -> tie between 0 and 1 -> 0
    np.testing.assert_array_equal(out["choices"], [0, 2, 0])


def test_exponential_weights_hedge_the_adversary() -> None:
    out = no_regret.follow_the_regularized_leader(ADVERSARY, eta=1.0)
    # round 1: w = [1/2, 1/2] -> 0.25; round 2: w ~ [e^-0.5, 1] = [0.3775, 0.6225] -> 0.6225;
    # round 3: w ~ [e^-0.5, e^-1] = [0.6225, 0.3775] -> 0.6225; round 4: w ~ [e^-1.5, e^-1] -> 0.6225
    np.testing.assert_allclose(out["weights"][0], [0.5, 0.5])
    np.testing.assert_allclose(out["weights"][1], [0.37754, 0.62246], atol=1e-5)
    np.testing.assert_allclose(out["learner_loss"], [0.25, 0.62246, 0.62246, 0.62246], atol=1e-5)
    np.testing.assert_allclose(out["cumulative_regret"], [0.25, 0.37246, 0.49492, 0.61738], atol=1e-5)
    assert out["cumulative_regret"][-1] < no_regret.follow_the_leader(ADVERSARY)["cumulative_regret"][-1]


def test_dagger_regret_reads_the_learner_off_the_diagonal() -> None:
    # L[i, j]: iterate j on D_i; N = 2 rounds, 3 iterates. The learner plays iterate i in round i.
    loss = np.array([[3.0, 2.0, 1.0], [4.0, 1.5, 0.5]])
    out = no_regret.dagger_regret(loss)
    np.testing.assert_allclose(out["learner_loss"], [3.0, 1.5])
    # best fixed in hindsight: cumsum rows [3, 2, 1] then [7, 3.5, 1.5] -> 1, 1.5
    np.testing.assert_allclose(out["cumulative_regret"], [2.0, 3.0])
    np.testing.assert_allclose(out["average_regret"], [2.0, 1.5])
