"""MLPPolicy: a row's action is a function of that row alone, bit for bit; the compiled forward
pass computes exactly its documented float32 operations, in their order."""

import json
import subprocess
import sys

import numpy as np
import pytest

from mcquad.errors import DataError, InvalidArgument
from mcquad.policies.mlp import FORWARDS, MLPPolicy


def random_mlp(act_dim=8, width=128, forward="compiled", layer_norm=True):
    return MLPPolicy.random(27, act_dim, width=width, seed=0, forward=forward, layer_norm=layer_norm)


def observations(n, dim, seed=1):
    return np.random.default_rng(seed).normal(size=(n, dim)) * 3


@pytest.mark.parametrize("forward", ["compiled", "rows"])
@pytest.mark.parametrize("act_dim, width, layer_norm", [(1, 128, True), (8, 128, True), (8, 256, True),
                                                        (3, 13, True), (2, 37, True), (7, 37, False)])
def test_rows_are_batch_invariant(forward, act_dim, width, layer_norm):
    # 1 output: matrix-vector products; widths 13 and 37: remainders of every unrolled loop
    mlp = random_mlp(act_dim, width, forward, layer_norm)
    obs = observations(3 * 64 + 5, mlp.obs_dim)
    alone = np.concatenate([mlp(obs[i:i + 1]) for i in range(len(obs))])
    for n in (2, 3, 4, 5, 15, 16, 17, 63, 64, 65, len(obs)):  # a row at every position of a block or tile
        np.testing.assert_array_equal(mlp(obs[:n]), alone[:n])
    for s in range(1, 6):  # each row at other positions, among other rows
        perm = np.random.default_rng(s).permutation(len(obs))
        np.testing.assert_array_equal(mlp(obs[perm]), alone[perm])
    assert mlp(obs[:0]).shape == (0, act_dim)


def test_non_finite_rows_stay_in_their_row():
    mlp = random_mlp()
    obs = observations(9, mlp.obs_dim)
    alone = np.concatenate([mlp(obs[i:i + 1]) for i in range(len(obs))])
    bad = obs.copy()
    bad[2, 3], bad[5, 0] = np.nan, np.inf
    out = mlp(bad)
    assert np.isnan(out[2]).all()  # NaN propagates, as in NumPy
    keep = [i for i in range(9) if i not in (2, 5)]
    np.testing.assert_array_equal(out[keep], alone[keep])


def reference64(mlp, obs):
    x = np.clip((obs - mlp.mean) / mlp.std, -mlp.clip, mlp.clip)
    for i, (w, b) in enumerate(mlp.layers):
        w, b = w.astype(np.float64), b.astype(np.float64)
        if w.ndim == 2:
            x = x @ w + b
            if not mlp.layer_norm and i < len(mlp.layers) - 1:  # SAC's actors: ReLU alone
                x = np.maximum(x, 0)
        else:
            x = (x - x.mean(1, keepdims=True)) / np.sqrt(x.var(1, keepdims=True) + 1e-5)
            x = np.maximum(x * w + b, 0)
    return mlp.low + (np.tanh(x) + 1) * 0.5 * (mlp.high - mlp.low)


@pytest.mark.parametrize("layer_norm", [True, False])
@pytest.mark.parametrize("forward", FORWARDS)
def test_forward_is_the_formulas(forward, layer_norm):
    # against a float64 reference of the same network: float32 rounding only
    mlp = random_mlp(forward=forward, layer_norm=layer_norm)
    obs = observations(40, mlp.obs_dim, seed=3)
    np.testing.assert_allclose(mlp(obs), reference64(mlp, obs), rtol=0, atol=2e-6)


def _lane_sum(x):
    """Row sums of x (n, m) float32 in the kernel's order: 16 strided partial sums added in lane
    order, then the m % 16 last columns."""
    n, m = x.shape
    top = m - m % 16
    part = np.zeros((n, 16), np.float32)
    for i in range(0, top, 16):
        part = part + x[:, i:i + 16]
    s = np.zeros(n, np.float32)
    for lane in range(16):
        s = s + part[:, lane]
    for i in range(top, m):
        s = s + x[:, i]
    return s


def in_order_float32(mlp, obs):
    """The documented operations one NumPy float32 operation at a time (NumPy never fuses a
    multiply and an add), each sum in the kernel's order."""
    x = np.clip((obs - mlp.mean) / mlp.std, -mlp.clip, mlp.clip).astype(np.float32)
    for i, (w, b) in enumerate(mlp.layers):
        if w.ndim == 2:
            acc = np.zeros((len(x), w.shape[1]), np.float32)
            for k in range(w.shape[0]):
                acc = acc + x[:, k:k + 1] * w[k]
            x = acc + b
            if not mlp.layer_norm and i < len(mlp.layers) - 1:
                x = np.maximum(x, np.float32(0))
        else:
            count = np.float32(x.shape[1])
            x = x - (_lane_sum(x) / count)[:, None]
            sd = np.sqrt(_lane_sum(x * x) / count + np.float32(1e-5))
            x = np.maximum(x / sd[:, None] * w + b, np.float32(0))
    u = np.tanh(x.astype(np.float64))
    return mlp.low + (u + 1.0) * 0.5 * (mlp.high - mlp.low)


@pytest.mark.parametrize("act_dim, width, layer_norm", [(8, 128, True), (1, 13, True), (6, 37, True),
                                                        (7, 256, False), (2, 13, False)])
def test_compiled_forward_is_its_float32_operations_bit_for_bit(act_dim, width, layer_norm):
    # the compiler neither fused, reordered nor widened anything
    mlp = random_mlp(act_dim, width, layer_norm=layer_norm)
    obs = observations(23, mlp.obs_dim, seed=4)
    np.testing.assert_array_equal(mlp(obs), in_order_float32(mlp, obs))


def test_shipped_policies_are_float32_close_to_float64_and_their_operations_bit_for_bit():
    # measured on 2,000 such observations: max |compiled - float64| 3e-6 (IDP) to 1.6e-5
    # (HalfCheetah, Swimmer) of the half range, 1.0-2.1x that of one-row BLAS products
    from mcquad import policies

    names = [n for n in policies.available() if n.startswith("dau/")]
    if not names:
        pytest.skip("no dau weights shipped")
    for name in names:
        p = policies.load(name)
        obs = observations(200, p.obs_dim, seed=5) * p.std / 3 + p.mean  # the policy's own scale
        want = reference64(p, obs)
        np.testing.assert_allclose(p(obs), want, rtol=0, atol=4e-5 * np.max(p.high - p.low) / 2, err_msg=name)
        np.testing.assert_array_equal(p(obs), in_order_float32(p, obs), err_msg=name)


def test_bad_forward_and_layouts_are_one_line_errors():
    with pytest.raises(InvalidArgument, match="forward must be one of compiled, rows, whole, float64, got .blas."):
        random_mlp(forward="blas")
    mlp = random_mlp(width=16)
    arrays = {"meta": json.dumps(mlp.meta), "obs_mean": mlp.mean, "obs_std": mlp.std,
              "act_low": mlp.low, "act_high": mlp.high}
    w0, b0 = mlp.layers[0]
    arrays |= {"layer00_weight": w0.T, "layer00_bias": b0, "layer01_weight": np.ones(16, np.float32),
               "layer01_bias": np.zeros(16, np.float32)}  # a LayerNorm with no Linear after it
    with pytest.raises(DataError, match="expected the layers Linear, .LayerNorm, Linear.*, got LN"):
        MLPPolicy(arrays)
    w1, b1 = mlp.layers[-1]
    arrays |= {"layer03_weight": w1.T[:, :15], "layer03_bias": b1}  # 15 inputs after a width of 16
    with pytest.raises(DataError, match=r"layer 2 has weight \(8, 15\) and bias \(8,\) after a layer of width 16"):
        MLPPolicy(arrays)
    arrays |= {"layer03_weight": w1.T, "obs_std": mlp.std[:-1]}
    with pytest.raises(DataError, match="do not match the layers or the normalisation"):
        MLPPolicy(arrays)
    arrays["obs_std"] = mlp.std
    assert MLPPolicy(arrays)(np.zeros((2, 27))).shape == (2, 8)


def test_compiled_kernel_is_loaded_from_the_disk_cache_by_a_new_process():
    random_mlp()(np.zeros((1, 27)))  # compiled (and cached) here, or loaded from the cache
    code = ("import json, numpy as np; from mcquad.policies.mlp import MLPPolicy, _forward; "
            "MLPPolicy.random(27, 8)(np.zeros((3, 27))); "
            "print(json.dumps([sum(_forward.stats.cache_hits.values()), "
            "sum(_forward.stats.cache_misses.values())]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == [1, 0]
