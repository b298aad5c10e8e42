"""No-regret diagnostics for DAgger, which is Follow-The-Leader on the per-iteration losses.

`losses` is [T, K]: round t's loss of policy k. Regret after t rounds is
    R_t = sum_{i<=t} l_i(choice_i) - min_k sum_{i<=t} l_i(k),
the learner's cumulative loss minus that of the best fixed policy in hindsight. DAgger's guarantee rests on
the average regret R_t / t going to 0. For a DAgger run, L[i, j] = loss of iterate pi_j on D_i, and the
learner's choice at round i is pi_i itself, so `dagger_regret(L)` reads the run's regret off the diagonal.
"""

from __future__ import annotations

import numpy as np


def _regret(losses: np.ndarray, learner: np.ndarray) -> dict[str, np.ndarray]:
    t = np.arange(1, losses.shape[0] + 1)
    best_fixed = np.min(np.cumsum(losses, axis=0), axis=1)
    cumulative = np.cumsum(learner) - best_fixed
    return {"learner_loss": learner, "cumulative_regret": cumulative, "average_regret": cumulative / t}


def follow_the_leader(losses: np.ndarray) -> dict[str, np.ndarray]:
    """Each round, play the policy with the lowest cumulative loss so far (round 1: index 0; ties: lowest index).

    Returns choices [T], learner_loss [T], cumulative_regret [T], average_regret [T].
    """
    losses = np.asarray(losses, np.float64)
    past = np.vstack([np.zeros((1, losses.shape[1])), np.cumsum(losses, axis=0)[:-1]])  # before round t
    choices = np.argmin(past, axis=1)  # argmin returns the first (lowest) index on ties; round 1 -> 0
    learner = losses[np.arange(losses.shape[0]), choices]
    return {"choices": choices, **_regret(losses, learner)}


def follow_the_regularized_leader(losses: np.ndarray, eta: float) -> dict[str, np.ndarray]:
    """FTRL with the entropic regularizer = exponential weights: w_t(k) ~ exp(-eta * sum_{i<t} l_i(k)).

    Returns weights [T, K], learner_loss [T] (the expected loss sum_k w_t(k) l_t(k)) and the regret fields.
    """
    losses = np.asarray(losses, np.float64)
    past = np.vstack([np.zeros((1, losses.shape[1])), np.cumsum(losses, axis=0)[:-1]])
    logits = -eta * past
    logits -= logits.max(axis=1, keepdims=True)  # stable softmax
    weights = np.exp(logits)
    weights /= weights.sum(axis=1, keepdims=True)
    learner = np.sum(weights * losses, axis=1)
    return {"weights": weights, **_regret(losses, learner)}


def dagger_regret(loss_matrix: np.ndarray) -> dict[str, np.ndarray]:
    """Empirical regret of a DAgger run from L[i, j] (iterate j on D_i); the learner plays pi_i at round i."""
    loss_matrix = np.asarray(loss_matrix, np.float64)
    learner = np.diag(loss_matrix).copy()
    return _regret(loss_matrix, learner)
