"""The aggregation buffer: exact union while it fits, a uniform reservoir beyond, windows within episodes."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from student import buffer


def segments(ids: np.ndarray, history: int = 2, steps: int = 3) -> buffer.Segments:
    """Segments whose every frame value is the segment's id."""
    n = len(ids)
    return buffer.Segments(
        frames=jnp.broadcast_to(jnp.asarray(ids, jnp.float32)[:, None, None], (n, history - 1 + steps, 1)),
        episode_step=jnp.full((n, steps), 10, jnp.int32),
        action=jnp.zeros((n, steps, 1)),
        latent=jnp.zeros((n, steps, 1)),
        priority=jnp.zeros((n, steps)),
    )


def held_ids(buf: buffer.Buffer) -> list[int]:
    return [int(x) for x in np.asarray(buf.data.frames[: int(buf.size), 0, 0])]


def test_union_of_iterations_while_it_fits() -> None:
    buf = buffer.empty(20, 2, 3, 1, 1, 1)
    for i, ids in enumerate((np.arange(0, 5), np.arange(5, 12), np.arange(12, 15))):
        buf = buffer.add(buf, segments(ids), jax.random.PRNGKey(i), reservoir=True)
    assert int(buf.size) == 15 and int(buf.seen) == 15
    assert held_ids(buf) == list(range(15))


def test_ring_keeps_the_newest() -> None:
    buf = buffer.add(buffer.empty(4, 2, 3, 1, 1, 1), segments(np.arange(10)), jax.random.PRNGKey(0), reservoir=False)
    assert sorted(held_ids(buf)) == [6, 7, 8, 9]


def test_reservoir_keeps_a_uniform_sample_of_everything_seen() -> None:
    """Offer 100 segments to a 10-slot reservoir 500 times: every segment should survive with p = 0.1,
    whether it came early or late. Chi-square over arrival deciles, 9 dof: P(chi2 > 27.9) = 0.001."""
    cap, n, trials = 10, 100, 500
    offer = jax.jit(
        jax.vmap(
            lambda k: buffer.add(buffer.empty(cap, 1, 1, 1, 1, 1), segments(np.arange(n), 1, 1), k, reservoir=True)
        )
    )
    kept = np.asarray(offer(jax.random.split(jax.random.PRNGKey(0), trials)).data.frames[:, :, 0, 0]).astype(int)
    counts = np.bincount(kept.ravel() // 10, minlength=10)  # survivors per arrival decile
    expected = trials * cap / 10
    chi2 = float(np.sum((counts - expected) ** 2 / expected))
    assert chi2 < 27.9, (counts, chi2)
    assert all(len(set(row)) == cap for row in kept)  # no segment is stored twice


def test_windows_never_cross_an_episode_boundary() -> None:
    history, steps = 4, 6
    frames = jnp.arange(history - 1 + steps, dtype=jnp.float32)[None, :, None]  # frame value = its position
    # The episode that was running at the segment's start is 10 steps old; a new one starts at step 3.
    episode_step = jnp.array([[10, 11, 12, 0, 1, 2]], jnp.int32)
    zeros = jnp.zeros((1, steps, 1))
    data = buffer.Segments(frames=frames, episode_step=episode_step, action=zeros, latent=zeros, priority=zeros[..., 0])
    got = buffer.windows(data, jnp.zeros(6, jnp.int32), jnp.arange(6), history)[..., 0]
    # step t's own frame sits at position t + 3; from step 3 on, positions before 6 are padded with frame 6
    np.testing.assert_array_equal(
        np.asarray(got),
        [[0, 1, 2, 3], [1, 2, 3, 4], [2, 3, 4, 5], [6, 6, 6, 6], [6, 6, 6, 7], [6, 6, 7, 8]],
    )


def test_sample_draws_only_filled_segments() -> None:
    buf = buffer.add(buffer.empty(50, 2, 3, 1, 1, 1), segments(np.arange(7) + 100), jax.random.PRNGKey(0), True)
    w, _, _ = buffer.sample(buf, jax.random.PRNGKey(1), 500, 2)
    assert set(np.unique(np.asarray(w))) <= set(range(100, 107))


def test_prioritized_sampling_draws_frames_in_proportion_to_their_disagreement() -> None:
    """dagger.priority: frame f is drawn with probability proportional to (d_f + 0.001 mean d)^alpha, over the
    filled segments only. Chi-square over the 12 frames, 11 dof: P(chi2 > 31.3) = 0.001."""
    steps, n = 4, 40_000
    d = jnp.array([[1.0, 2.0, 0.0, 4.0], [0.5, 0.5, 8.0, 1.0], [3.0, 0.0, 0.0, 2.0]])
    seg = segments(np.arange(3), 1, steps).replace(priority=d, action=jnp.arange(1.0, 13.0).reshape(3, steps, 1))
    buf = buffer.add(buffer.empty(5, 1, steps, 1, 1, 1), seg, jax.random.PRNGKey(0), reservoir=True)
    for alpha in (1.0, 0.5):
        weights = buffer.priority_weights(buf, alpha)
        _, a, _ = buffer.sample(buf, jax.random.PRNGKey(1), n, 1, weights)
        counts = np.bincount(np.asarray(a[:, 0]).astype(int), minlength=13)  # label: 1 + the frame's index
        assert counts[0] == 0  # (the empty slots' label): never drawn
        counts = counts[1:]
        want = np.power(np.asarray(d).ravel() + 1e-3 * float(jnp.mean(d)), alpha)
        expected = n * want / want.sum()
        chi2 = float(np.sum((counts - expected) ** 2 / expected))
        assert chi2 < 31.3, (alpha, counts, expected.round())
        assert counts[[2, 9, 10]].sum() < 0.01 * n  # frames the student matched are drawn, but seldom
        share = float(buffer.effective_share(weights, buf.size))
        assert 0.0 < share < 1.0
    uniform = buffer.priority_weights(buf, 0.0)  # alpha 0 is the plain union: every frame alike
    assert float(buffer.effective_share(uniform, buf.size)) == pytest.approx(1.0)
