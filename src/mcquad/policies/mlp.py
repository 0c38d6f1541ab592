"""Inference for exported DAU actors in NumPy and a compiled Numba kernel (no torch).

An ``.npz`` written by :func:`mcquad.dau.trainer.export_npz` holds
``meta`` (JSON: name, env_id, env_kwargs, obs_dim, act_dim, obs_clip, ...),
``obs_mean``/``obs_std`` (obs_dim,), ``act_low``/``act_high`` (act_dim,) and
the actor layers ``layerNN_weight``/``layerNN_bias`` in torch ``nn.Sequential``
order: Linear, LayerNorm, ReLU blocks and a final Linear, then tanh.
"""

from __future__ import annotations

import json
from pathlib import Path

import numba
import numpy as np

from ..errors import DataError, InvalidArgument

_LN_EPS = 1e-5  # torch.nn.LayerNorm default
FORWARDS = ("compiled", "rows", "whole", "float64")
"""The forward passes of :class:`MLPPolicy`; the first is the default."""

_BLOCK = 4  # rows per pass of the compiled kernel (each weight is loaded once per block)
_LANES = 16  # partial sums of a layer norm's reductions
_f32 = np.float32
_jit = numba.njit(cache=True, nogil=True)  # compiled once, cached on disk, releases the GIL


@_jit
def _affine_block(x, n_in, w, b, out):
    """``out[i, :n_out] = x[i, :n_in] @ w + b`` for the ``_BLOCK`` (= 4) rows of ``x``.

    x, out : (4, width) float32; w : (n_in, n_out) float32; b : (n_out,) float32.
    Each output is ``((x[0] w[0] + x[1] w[1]) + ...) + x[n_in-1] w[n_in-1]``, then ``+ b``:
    one float32 multiply and one add per term, in this order, never fused, so that
    vectorising the loop over outputs cannot change a bit.  Four terms are added per
    pass over an output (the same order, fewer loads and stores of the partial sums).
    """
    n_out = w.shape[1]
    o0, o1, o2, o3 = out[0], out[1], out[2], out[3]
    x0, x1, x2, x3 = x[0], x[1], x[2], x[3]
    for j in range(n_out):
        o0[j] = o1[j] = o2[j] = o3[j] = 0.0
    k4 = n_in - n_in % 4
    for k in range(0, k4, 4):
        a0, b0, c0, d0 = x0[k], x0[k + 1], x0[k + 2], x0[k + 3]
        a1, b1, c1, d1 = x1[k], x1[k + 1], x1[k + 2], x1[k + 3]
        a2, b2, c2, d2 = x2[k], x2[k + 1], x2[k + 2], x2[k + 3]
        a3, b3, c3, d3 = x3[k], x3[k + 1], x3[k + 2], x3[k + 3]
        wa, wb, wc, wd = w[k], w[k + 1], w[k + 2], w[k + 3]
        for j in range(n_out):
            pa, pb, pc, pd = wa[j], wb[j], wc[j], wd[j]
            o0[j] = o0[j] + a0 * pa + b0 * pb + c0 * pc + d0 * pd
            o1[j] = o1[j] + a1 * pa + b1 * pb + c1 * pc + d1 * pd
            o2[j] = o2[j] + a2 * pa + b2 * pb + c2 * pc + d2 * pd
            o3[j] = o3[j] + a3 * pa + b3 * pb + c3 * pc + d3 * pd
    for k in range(k4, n_in):
        a0, a1, a2, a3 = x0[k], x1[k], x2[k], x3[k]
        wa = w[k]
        for j in range(n_out):
            pa = wa[j]
            o0[j] += a0 * pa
            o1[j] += a1 * pa
            o2[j] += a2 * pa
            o3[j] += a3 * pa
    for j in range(n_out):
        o0[j] += b[j]
        o1[j] += b[j]
        o2[j] += b[j]
        o3[j] += b[j]


@_jit
def _sum(x, n, part):
    """Sum of ``x[:n]`` (float32) in a fixed order: ``_LANES`` strided partial sums, added
    in lane order, then the ``n % _LANES`` last elements in turn.  ``part``: scratch."""
    m = n - n % _LANES
    for lane in range(_LANES):
        part[lane] = 0.0
    for i in range(0, m, _LANES):
        for lane in range(_LANES):
            part[lane] += x[i + lane]
    s = _f32(0.0)
    for lane in range(_LANES):
        s += part[lane]
    for i in range(m, n):
        s += x[i]
    return s


@_jit
def _layer_norm_relu(h, n, gain, shift, sq, part):
    """In place on ``h[:n]`` (float32): ``max((h - mu) / sqrt(var + eps) * gain + shift, 0)``,
    ``mu`` and ``var`` the mean and (biased) variance of ``h[:n]``, as ``torch.nn.LayerNorm``
    then ReLU; NaN propagates."""
    count = _f32(n)
    mu = _sum(h, n, part) / count
    for j in range(n):
        h[j] -= mu
        sq[j] = h[j] * h[j]
    sd = np.sqrt(_sum(sq, n, part) / count + _f32(_LN_EPS))
    for j in range(n):
        v = h[j] / sd * gain[j] + shift[j]
        h[j] = 0.0 if v < 0.0 else v


@_jit
def _forward(obs, mean, std, clip, params, shapes, norm, out):
    """The network's output before tanh, ``out`` (n, act_dim) float32, for ``obs`` (n, obs_dim) float64.

    params : float32, every layer's arrays one after the other: per Linear its weight
        (n_in, n_out) stored row-major then its bias, per LayerNorm its gain then shift;
    shapes : (layers, 2) int64, each Linear's (n_in, n_out); a ReLU follows every Linear but
        the last, preceded by a LayerNorm if ``norm``.

    Rows go through in blocks of ``_BLOCK`` (the last one padded with zero rows); within a block
    every row takes the same operations in the same order, and nothing mixes rows, so a row's
    result is the same bits whatever the batch and wherever the row is in it.
    """
    n, d = obs.shape
    last = shapes.shape[0] - 1
    width = max(d, shapes[:, 1].max())
    a = np.zeros((_BLOCK, width), np.float32)
    b = np.zeros((_BLOCK, width), np.float32)
    sq = np.empty(width, np.float32)
    part = np.empty(_LANES, np.float32)
    for r0 in range(0, n, _BLOCK):
        for i in range(_BLOCK):
            r = r0 + i
            for k in range(d):
                v = 0.0
                if r < n:  # np.clip((x - mean) / std, -clip, clip), in float64
                    v = (obs[r, k] - mean[k]) / std[k]
                    if v < -clip:
                        v = -clip
                    elif v > clip:
                        v = clip
                a[i, k] = v
        at = 0
        for layer in range(last + 1):
            n_in, n_out = shapes[layer, 0], shapes[layer, 1]
            w = params[at:at + n_in * n_out].reshape((n_in, n_out))
            at += n_in * n_out
            _affine_block(a, n_in, w, params[at:at + n_out], b)
            at += n_out
            a, b = b, a
            if layer < last and norm:
                gain, shift = params[at:at + n_out], params[at + n_out:at + 2 * n_out]
                at += 2 * n_out
                for i in range(_BLOCK):
                    _layer_norm_relu(a[i], n_out, gain, shift, sq, part)
            elif layer < last:
                for i in range(_BLOCK):
                    for j in range(n_out):
                        if a[i, j] < 0.0:
                            a[i, j] = 0.0
        n_out = shapes[last, 1]
        for i in range(min(_BLOCK, n - r0)):
            for j in range(n_out):
                out[r0 + i, j] = a[i, j]
    return out


class MLPPolicy:
    """``policy(obs (batch, obs_dim), t=None) -> actions (batch, act_dim)`` in the
    env's action range; the policy is time-invariant and ignores ``t``.

    Attributes: ``name``, ``env_id`` (Gymnasium v5 id), ``env_kwargs``,
    ``obs_dim``, ``act_dim``, ``meta`` (everything stored with the weights),
    ``forward`` (one of :data:`FORWARDS`).

    The network: ``x = clip((obs - obs_mean) / obs_std, -obs_clip, obs_clip)`` in
    float64, then in float32 Linear, (LayerNorm, ReLU, Linear)* (DAU's actors) or
    Linear, (ReLU, Linear)* (``meta["layer_norm"]`` false: SAC's), then
    ``u = tanh(x)`` in float64 and ``act_low + (u + 1) / 2 * (act_high - act_low)``.

    **Batch invariance.**  A row's action depends on that row alone, bit for
    bit, whatever else is in the batch.  A BLAS matrix product does not give
    that: its kernel and summation order depend on the matrix shape (one row
    goes through a matrix-vector kernel, a batch through blocked matrix-matrix
    code), and on some CPUs a row rounds differently at another position within
    a kernel's tile (measured on an AMD EPYC with OpenBLAS 0.3.31), so chaotic
    dynamics would turn the other starts of a batch into a different trajectory.
    ``forward`` chooses how the products are computed:

    - ``"compiled"`` (default): a compiled kernel whose every sum runs in an order
      fixed by the code (each output of a Linear sums its terms in input order,
      each LayerNorm reduction in 16 strided partial sums added in lane order),
      one float32 multiply and one add per term, never fused; rows go through in
      blocks of 4 that share each loaded weight.  Batch invariant by construction
      and cheaper than one whole-batch BLAS product (0.68-0.80x its CPU at 250 rows
      on the shipped policies, ``benchmarks/README.md``).
    - ``"rows"``: one BLAS product per row (a stack of (1, in) @ (in, out)
      products): batch invariant, but 1.25-1.56x the CPU of ``"whole"`` at
      250 rows.
    - ``"whole"``: one BLAS product over the whole batch; batch-variant, for
      comparison only.
    - ``"float64"``: the whole batch in float64 (weights widened exactly), the
      reference the others are measured against.

    The float32 passes agree with ``"float64"`` to float32 rounding (on the shipped
    policies within 1.6e-5 of the half range; ``benchmarks/collect.py --accuracy``),
    not with each other bit for bit: BLAS sums in its own order, with fused multiply-adds.
    """

    def __init__(self, arrays: dict, name: str | None = None, forward: str = FORWARDS[0]):
        if forward not in FORWARDS:
            raise InvalidArgument(f"forward must be one of {', '.join(FORWARDS)}, got {forward!r}")
        self.meta = json.loads(str(arrays["meta"]))
        self.name = name or self.meta["name"]
        self.env_id = self.meta["env_id"]
        self.env_kwargs = dict(self.meta["env_kwargs"])
        self.obs_dim, self.act_dim = int(self.meta["obs_dim"]), int(self.meta["act_dim"])
        self.clip = float(self.meta["obs_clip"])
        self.mean = np.asarray(arrays["obs_mean"], np.float64)
        self.std = np.asarray(arrays["obs_std"], np.float64)
        self.low = np.asarray(arrays["act_low"], np.float64)
        self.high = np.asarray(arrays["act_high"], np.float64)
        idx = sorted({int(k[5:7]) for k in arrays if k.startswith("layer")})
        # each index is a Linear (2-d weight) or a LayerNorm (1-d weight)
        self.layers = []
        for i in idx:
            w = np.asarray(arrays[f"layer{i:02d}_weight"], np.float32)
            self.layers.append((np.ascontiguousarray(w.T) if w.ndim == 2 else w,
                                np.asarray(arrays[f"layer{i:02d}_bias"], np.float32)))
        self.layer_norm = bool(self.meta.get("layer_norm", True))
        kinds = "".join("L" if w.ndim == 2 else "N" for w, _ in self.layers)
        if kinds != "L" + ("NL" if self.layer_norm else "L") * (kinds.count("L") - 1):
            want = "Linear, (LayerNorm, Linear)*" if self.layer_norm else "Linear+"
            raise DataError(f"policy {self.name!r}: expected the layers {want}, "
                            f"got {kinds} (L = Linear, N = LayerNorm)")
        width = self.obs_dim  # the compiled kernel reads what these shapes say, unchecked
        for i, (w, b) in enumerate(self.layers):
            n_in, n_out = w.shape if w.ndim == 2 else (width, width)
            if n_in != width or w.shape[-1] != n_out or b.shape != (n_out,):
                raise DataError(f"policy {self.name!r}: layer {i} has weight {w.shape[::-1]} and bias "
                                f"{b.shape} after a layer of width {width}")
            width = n_out
        if width != self.act_dim or any(a.shape != (n,) for a, n in ((self.mean, self.obs_dim),
                                        (self.std, self.obs_dim), (self.low, self.act_dim),
                                        (self.high, self.act_dim))):
            raise DataError(f"policy {self.name!r}: obs_dim {self.obs_dim}, act_dim {self.act_dim} do not "
                            f"match the layers or the normalisation and action-range arrays")
        # the compiled kernel's arguments: every layer's arrays in one buffer, the Linear shapes
        self._params = np.concatenate([a.ravel() for layer in self.layers for a in layer])
        self._shapes = np.array([w.shape for w, _ in self.layers if w.ndim == 2], np.int64)
        self.forward = forward

    def __call__(self, obs, t=None):
        x = np.asarray(obs, np.float64)
        if x.ndim != 2 or x.shape[1] != self.obs_dim:
            raise InvalidArgument(f"obs must have shape (batch, {self.obs_dim}), got {x.shape}")
        if self.forward == "compiled":
            y = _forward(np.ascontiguousarray(x), self.mean, self.std, self.clip, self._params, self._shapes,
                         self.layer_norm, np.empty((len(x), self.act_dim), np.float32))
        else:
            y = self._blas(x)
        u = np.tanh(y.astype(np.float64))
        return self.low + (u + 1.0) * 0.5 * (self.high - self.low)

    def _blas(self, x):
        """The output before tanh by NumPy and BLAS: one product per row or one for the whole batch
        (float32), or the whole batch in float64."""
        n = len(x)
        rows = 1 if self.forward == "rows" else max(n, 1)
        dtype = np.float64 if self.forward == "float64" else np.float32
        blocks = np.zeros((-(-n // rows), rows, self.obs_dim), dtype)
        flat = blocks.reshape(-1, self.obs_dim)
        flat[:n] = np.clip((x - self.mean) / self.std, -self.clip, self.clip)
        x = blocks
        # In place, in the order of the formulas: (x - mu) / sqrt(var + eps) * w + b, then ReLU.
        for k, (w, b) in enumerate(self.layers):
            w, b = w.astype(dtype, copy=False), b.astype(dtype, copy=False)
            if w.ndim == 2:  # stored transposed: (in, out); one (rows, in) @ (in, out) product per block
                x = x @ w
                x += b
                if not self.layer_norm and k < len(self.layers) - 1:
                    np.maximum(x, 0.0, out=x)
            else:  # LayerNorm then ReLU
                x -= x.mean(-1, keepdims=True)
                var = np.square(x).mean(-1, keepdims=True)
                var += _LN_EPS
                x /= np.sqrt(var)
                x *= w
                x += b
                np.maximum(x, 0.0, out=x)
        return x.reshape(-1, x.shape[-1])[:n]

    def __repr__(self):
        return (f"MLPPolicy({self.name!r}, env_id={self.env_id!r}, obs_dim={self.obs_dim}, "
                f"act_dim={self.act_dim})")

    @classmethod
    def random(cls, obs_dim: int, act_dim: int, width: int = 128, seed: int = 0, env_id: str = "",
               forward: str = FORWARDS[0], layer_norm: bool = True) -> MLPPolicy:
        """A random actor of the exported layout: 2 x (Linear, LayerNorm, ReLU) of ``width``, Linear, tanh
        (without the LayerNorms if not ``layer_norm``).

        Actions in [-1, 1]; for tests and benchmarks.
        """
        rng = np.random.default_rng(seed)
        meta = {"name": f"random-2x{width}", "env_id": env_id, "env_kwargs": {}, "obs_dim": obs_dim,
                "act_dim": act_dim, "obs_clip": 10.0, "layer_norm": layer_norm}
        arrays = {"meta": json.dumps(meta), "obs_mean": rng.normal(size=obs_dim) * 0.1,
                  "obs_std": rng.uniform(0.5, 2.0, obs_dim), "act_low": -np.ones(act_dim),
                  "act_high": np.ones(act_dim)}
        sizes, i = [obs_dim, width, width, act_dim], 0
        for k, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
            arrays[f"layer{i:02d}_weight"] = (rng.normal(size=(b, a)) / np.sqrt(a)).astype(np.float32)
            arrays[f"layer{i:02d}_bias"] = (rng.normal(size=b) * 0.1).astype(np.float32)
            if k < len(sizes) - 2 and layer_norm:  # LayerNorm at i + 1, ReLU (no parameters) at i + 2
                arrays[f"layer{i + 1:02d}_weight"] = rng.uniform(0.5, 1.5, b).astype(np.float32)
                arrays[f"layer{i + 1:02d}_bias"] = (rng.normal(size=b) * 0.1).astype(np.float32)
            i += 3
        return cls(arrays, forward=forward)


def save_npz(out, meta: dict, *, obs_mean, obs_std, act_low, act_high, layers: dict) -> Path:
    """Write an actor as the ``.npz`` :func:`load_npz` reads (the format's one writer): ``meta`` as
    JSON, the normalisation and action-range arrays, and ``layers`` (``layerNN_weight``/``_bias``)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out, meta=np.array(json.dumps(meta)), obs_mean=np.asarray(obs_mean), obs_std=np.asarray(obs_std),
             act_low=np.asarray(act_low, np.float64), act_high=np.asarray(act_high, np.float64), **layers)
    return out


def load_npz(path, name: str | None = None, forward: str = FORWARDS[0]) -> MLPPolicy:
    """The :class:`MLPPolicy` stored in ``path`` (an exported ``.npz``); ``forward`` as the class's."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"policy file {path} does not exist")
    with np.load(path, allow_pickle=False) as z:
        return MLPPolicy({k: z[k] for k in z.files}, name=name, forward=forward)
