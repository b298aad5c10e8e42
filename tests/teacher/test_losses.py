"""PPO numerics on hand-computed examples."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from teacher import losses, networks

REWARDS = jnp.array([[1.0], [2.0], [3.0]])  # [T=3, B=1]
VALUES = jnp.array([[0.5], [1.0], [1.5]])
NEXT = jnp.array([[1.0], [1.5], [2.0]])
GAMMA, LAM = 0.9, 0.8


def gae(dones: list[float], truncs: list[float], terminal: float = 0.0) -> np.ndarray:
    d = jnp.array(dones)[:, None]
    t = jnp.array(truncs)[:, None]
    adv, _ = losses.compute_gae(REWARDS, VALUES, NEXT, d, t, jnp.full((3, 1), terminal), GAMMA, LAM)
    return np.asarray(adv[:, 0])


def test_gae_three_steps_no_episode_end() -> None:
    # delta = r + 0.9 V' - V: 1.4, 2.35, 3.3; A2 = 3.3; A1 = 2.35 + 0.72 * 3.3; A0 = 1.4 + 0.72 * A1
    np.testing.assert_allclose(gae([0, 0, 0], [0, 0, 0]), [4.80272, 4.726, 3.3], rtol=1e-6)


def test_termination_cuts_the_bootstrap() -> None:
    # a fall at t=1: delta1 = 2 - 1.0 = 1.0, nothing flows back across it; A0 = 1.4 + 0.72 * 1.0
    np.testing.assert_allclose(gae([0, 1, 0], [0, 0, 0]), [2.12, 1.0, 3.3], rtol=1e-6)


def test_truncation_bootstraps_from_the_terminal_observation() -> None:
    # a time-out at t=1 with V(terminal obs) = 4: delta1 = 2 + 0.9 * 4 - 1.0 = 4.6; A0 = 1.4 + 0.72 * 4.6
    np.testing.assert_allclose(gae([0, 1, 0], [0, 1, 0], terminal=4.0), [4.712, 4.6, 3.3], rtol=1e-6)


def test_value_targets_are_advantages_plus_values() -> None:
    adv, target = losses.compute_gae(
        REWARDS, VALUES, NEXT, jnp.zeros((3, 1)), jnp.zeros((3, 1)), jnp.zeros((3, 1)), GAMMA, LAM
    )
    np.testing.assert_allclose(np.asarray(target), np.asarray(adv + VALUES), rtol=1e-6)


def batch(ratio: float, advantage: list[float]) -> tuple[jnp.ndarray, losses.Batch]:
    n = len(advantage)
    b = losses.Batch(
        obs=jnp.zeros((n, 1)),
        action=jnp.zeros((n, 1)),
        log_prob=jnp.zeros(n),
        old_mean=jnp.zeros((n, 1)),
        old_log_std=jnp.zeros((n, 1)),
        value=jnp.zeros(n),
        advantage=jnp.array(advantage),
        target=jnp.zeros(n),
    )
    return jnp.full(n, np.log(ratio)), b


@pytest.mark.parametrize("ratio", [0.5, 1.1, 1.5])
def test_ppo_clipping(ratio: float) -> None:
    """Normalized advantages are +1 and -1; the surrogate is min(r A, clip(r) A) per sample."""
    log_prob, b = batch(ratio, [1.0, -1.0])
    loss, m = losses.ppo_loss(log_prob, jnp.zeros(2), jnp.zeros(2), b, 0.2, False, 0.0, 0.0)
    a = np.array([1.0, -1.0]) / np.std([1.0, -1.0])
    expected = -np.mean(np.minimum(ratio * a, np.clip(ratio, 0.8, 1.2) * a))
    assert float(loss) == pytest.approx(expected, rel=1e-5)
    assert float(m["loss/clip_fraction"]) == (1.0 if abs(ratio - 1) > 0.2 else 0.0)


def test_value_clipping_takes_the_worse_error() -> None:
    log_prob, b = batch(1.0, [1.0, -1.0])
    b = b.replace(value=jnp.zeros(2), target=jnp.array([1.0, 1.0]))
    # new value 0.5 moves 0.5 from the old 0 > clip 0.2: clipped prediction 0.2, error 0.64 > 0.25
    _, m = losses.ppo_loss(log_prob, jnp.full(2, 0.5), jnp.zeros(2), b, 0.2, True, 1.0, 0.0)
    assert float(m["loss/value"]) == pytest.approx(0.64, rel=1e-5)


def test_gaussian_helpers() -> None:
    mean, log_std, x = jnp.array([[0.0, 1.0]]), jnp.array([[0.0, np.log(2.0)]]), jnp.array([[1.0, 1.0]])
    expected = -0.5 - 0.5 * np.log(2 * np.pi) + (-np.log(2.0) - 0.5 * np.log(2 * np.pi))
    assert float(networks.gaussian_log_prob(mean, log_std, x)[0]) == pytest.approx(expected, rel=1e-6)
    assert float(networks.gaussian_kl(mean, log_std, mean, log_std)[0]) == pytest.approx(0.0, abs=1e-7)
    h = float(networks.gaussian_entropy(jnp.zeros((1, 3)))[0])
    assert h == pytest.approx(1.5 * np.log(2 * np.pi * np.e), rel=1e-6)
