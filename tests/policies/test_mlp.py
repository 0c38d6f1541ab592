"""MLPPolicy: a row's action is a function of that row alone, bit for bit."""

import numpy as np
import pytest

from mcquad.policies.mlp import MLPPolicy


def random_mlp(act_dim=8, width=128):
    return MLPPolicy.random(27, act_dim, width=width, seed=0)


@pytest.mark.parametrize("act_dim, width", [(1, 128), (8, 128), (8, 256)])  # 1 output: matrix-vector
def test_rows_are_batch_invariant(act_dim, width):
    mlp = random_mlp(act_dim, width)
    ROWS = mlp.rows
    assert ROWS == 1
    obs = np.random.default_rng(1).normal(size=(3 * 64 + 5, mlp.obs_dim)) * 3
    alone = np.concatenate([mlp(obs[i:i + 1]) for i in range(len(obs))])
    for n in (2, 15, 16, 17, 63, 64, 65, len(obs)):  # a row at every position of a BLAS tile
        np.testing.assert_array_equal(mlp(obs[:n]), alone[:n])
    perm = np.random.default_rng(2).permutation(len(obs))
    np.testing.assert_array_equal(mlp(obs[perm]), alone[perm])
    assert mlp(obs[:0]).shape == (0, act_dim)


def test_forward_is_the_formulas():
    # against a float64 reference of the same network: float32 rounding only
    mlp = random_mlp()
    obs = np.random.default_rng(3).normal(size=(40, mlp.obs_dim))
    x = np.clip((obs - mlp.mean) / mlp.std, -mlp.clip, mlp.clip)
    for w, b in mlp.layers:
        w, b = w.astype(np.float64), b.astype(np.float64)
        if w.ndim == 2:
            x = x @ w + b
        else:
            x = (x - x.mean(1, keepdims=True)) / np.sqrt(x.var(1, keepdims=True) + 1e-5)
            x = np.maximum(x * w + b, 0)
    np.testing.assert_allclose(mlp(obs), np.tanh(x), rtol=0, atol=1e-5)
