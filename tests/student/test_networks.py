"""The student's TCN: the hand-written convolutions equal flax's nn.Conv with the same parameters, and stay
fast inside lax.scan on CPU (where nn.Conv is compiled to a naive loop)."""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from student import networks
from student.config import StudentNetworkConfig


class ReferenceTCN(nn.Module):
    """The encoder written with nn.Conv (what networks.TCNEncoder replaces)."""

    cfg: StudentNetworkConfig
    latent_size: int

    @nn.compact
    def __call__(self, history: jax.Array) -> jax.Array:
        c = self.cfg
        x = nn.elu(nn.Dense(c.channels)(history))
        for d in c.dilations:
            x = nn.elu(nn.Conv(c.channels, (c.kernel,), kernel_dilation=(d,), padding="CAUSAL")(x))
            if x.shape[-2] >= 2:
                x = nn.elu(nn.Conv(c.channels, (2,), strides=(2,), padding="VALID")(x))
        x = x.reshape((*x.shape[:-2], -1))
        return nn.Dense(self.latent_size)(nn.elu(nn.Dense(128)(x)))


@pytest.mark.parametrize("history_len", [50, 13])
def test_tcn_equals_the_nn_conv_reference(history_len: int) -> None:
    cfg = StudentNetworkConfig(history_len=history_len)
    x = jax.random.normal(jax.random.PRNGKey(0), (3, history_len, 45))
    ours, ref = networks.TCNEncoder(cfg, 32), ReferenceTCN(cfg, 32)
    params = ours.init(jax.random.PRNGKey(1), x)
    ref_params = ref.init(jax.random.PRNGKey(2), x)
    assert jax.tree.map(jnp.shape, params) == jax.tree.map(jnp.shape, ref_params)  # checkpoints load either way
    np.testing.assert_allclose(ours.apply(params, x), ref.apply(params, x), rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize(("frames", "step"), [(50, 2), (13, 2), (6, 6), (25, 2)])
def test_frames_side_by_side_is_the_reshape_it_replaces(frames: int, step: int) -> None:
    """The copy the TCN uses instead of a reshape (student/networks.py frames_side_by_side) holds the same values in
    the same order, the newest frame dropped where `frames` is not a multiple of `step`, as the reshape did."""
    x = jax.random.normal(jax.random.PRNGKey(0), (3, 2, frames, 8))
    n = frames // step
    want = x[..., : n * step, :].reshape((3, 2, n, step * 8))
    np.testing.assert_array_equal(networks.frames_side_by_side(x, step), want)


def test_tcn_gradient_steps_inside_scan_have_no_convolution_op() -> None:
    """The TCN is written as matmuls (student/networks.py CausalConv) because XLA:CPU compiles a convolution
    inside a loop to a naive kernel, ~1000x slower; the program a fit runs must hold no convolution."""
    cfg = StudentNetworkConfig()
    enc = networks.TCNEncoder(cfg, 32)
    x = jax.random.normal(jax.random.PRNGKey(0), (512, cfg.history_len, 45))
    params = enc.init(jax.random.PRNGKey(1), x)
    grad = jax.grad(lambda p: jnp.sum(enc.apply(p, x) ** 2))

    def body(p: dict, _: None) -> tuple[dict, None]:
        return jax.tree.map(lambda a, g: a - 1e-4 * g, p, grad(p)), None

    program = jax.jit(lambda p: jax.lax.scan(body, p, None, 8)[0]).lower(params).as_text()
    assert "while" in program and "dot_general" in program  # the scan and the matmuls are there ...
    assert "convolution" not in program  # ... and no convolution
    reference = jax.jit(lambda p: ReferenceTCN(cfg, 32).apply(p, x)).lower(params).as_text()
    assert "convolution" in reference  # (the check would see one: nn.Conv lowers to it)


def test_the_gru_encoder_reads_the_window_oldest_first_and_keeps_batch_shapes() -> None:
    cfg = StudentNetworkConfig(encoder="gru", history_len=12, channels=8, gru_hidden=16)
    enc = networks.GRUEncoder(cfg, latent_size=4)
    history = jax.random.normal(jax.random.PRNGKey(0), (3, 2, 12, 45))
    params = enc.init(jax.random.PRNGKey(1), history)
    z = enc.apply(params, history)
    assert z.shape == (3, 2, 4)
    np.testing.assert_allclose(enc.apply(params, history[1]), z[1], atol=1e-6)  # any leading shape
    # the state after the newest frame: changing the newest frame changes z, and so does the oldest (recurrence)
    for t in (0, -1):
        assert not np.allclose(enc.apply(params, history.at[..., t, :].add(1.0)), z)


def test_the_evaluations_in_place_window_is_the_training_rule() -> None:
    """student.checkpoint.push_in_place (the CPU suite's student) gives push_frame's windows, resets included."""
    from student.checkpoint import push_in_place

    rng = np.random.default_rng(0)
    frames = rng.normal(size=(6, 3, 5)).astype(np.float32)  # steps x envs x proprio
    firsts = rng.random((6, 3)) < 0.3
    firsts[0] = True
    host = np.repeat(frames[0][:, None], 4, axis=1)
    device = jnp.asarray(host)
    for frame, first in zip(frames, firsts):
        push_in_place(host, frame, first)
        device = networks.push_frame(device, jnp.asarray(frame), jnp.asarray(first))
        np.testing.assert_array_equal(host, np.asarray(device))
