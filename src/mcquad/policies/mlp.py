"""NumPy inference for exported DAU actors (no torch).

An ``.npz`` written by :func:`mcquad.dau.trainer.export_npz` holds
``meta`` (JSON: name, env_id, env_kwargs, obs_dim, act_dim, obs_clip, ...),
``obs_mean``/``obs_std`` (obs_dim,), ``act_low``/``act_high`` (act_dim,) and
the actor layers ``layerNN_weight``/``layerNN_bias`` in torch ``nn.Sequential``
order: Linear, LayerNorm, ReLU blocks and a final Linear, then tanh.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import DataError, InvalidArgument

_LN_EPS = 1e-5  # torch.nn.LayerNorm default
ROWS = 1  # rows per matrix product by default (see MLPPolicy, "Batch invariance")


class MLPPolicy:
    """``policy(obs (batch, obs_dim), t=None) -> actions (batch, act_dim)`` in the
    env's action range; the policy is time-invariant and ignores ``t``.

    Attributes: ``name``, ``env_id`` (Gymnasium v5 id), ``env_kwargs``,
    ``obs_dim``, ``act_dim``, ``meta`` (everything stored with the weights).

    **Batch invariance.**  A row's action depends on that row alone, bit for
    bit, whatever else is in the batch.  A BLAS matrix product does not give
    that: its kernel and summation order depend on the matrix shape (one row
    goes through a matrix-vector kernel, a batch through blocked matrix-matrix
    code), so a row rounds differently alone than in a batch, and chaotic
    dynamics amplify the last bit into different trajectories.  Here the batch
    is zero-padded to a multiple of ``rows`` rows and multiplied as a stack of
    (rows, in) @ (in, out) products, so every row goes through a product of the
    same shape, at the same position, whatever the batch; the remaining operations are
    element-wise or reductions within a row.  The default is one row per product
    (``ROWS``): taller blocks are cheaper but not batch invariant on every CPU, as
    BLAS kernels compute a block's rows in tiles and on some CPUs (measured on an
    AMD EPYC with OpenBLAS 0.3.31) a row rounds differently at another position
    within its block (``benchmarks/README.md`` has the measured costs).
    ``rows=None`` multiplies the whole batch at once instead (batch-variant;
    ``benchmarks/collect.py`` compares the two).
    """

    def __init__(self, arrays: dict, name: str | None = None, rows: int | None = ROWS):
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
        self.rows = rows

    def __call__(self, obs, t=None):
        x = np.asarray(obs, np.float64)
        if x.ndim != 2 or x.shape[1] != self.obs_dim:
            raise InvalidArgument(f"obs must have shape (batch, {self.obs_dim}), got {x.shape}")
        n = len(x)
        rows = self.rows or max(n, 1)
        blocks = np.zeros((-(-n // rows), rows, self.obs_dim), np.float32)
        flat = blocks.reshape(-1, self.obs_dim)
        flat[:n] = np.clip((x - self.mean) / self.std, -self.clip, self.clip)
        x = blocks
        # In place, in the order of the formulas: (x - mu) / sqrt(var + eps) * w + b, then ReLU.
        # This runs every fine step of a collection, on the whole batch.
        for w, b in self.layers:
            if w.ndim == 2:  # stored transposed: (in, out); one (rows, in) @ (in, out) product per block
                x = x @ w
                x += b
            else:  # LayerNorm then ReLU
                x -= x.mean(-1, keepdims=True)
                var = np.square(x).mean(-1, keepdims=True)
                var += _LN_EPS
                x /= np.sqrt(var)
                x *= w
                x += b
                np.maximum(x, 0.0, out=x)
        u = np.tanh(x.reshape(-1, x.shape[-1])[:n].astype(np.float64))
        return self.low + (u + 1.0) * 0.5 * (self.high - self.low)

    def __repr__(self):
        return (f"MLPPolicy({self.name!r}, env_id={self.env_id!r}, obs_dim={self.obs_dim}, "
                f"act_dim={self.act_dim})")

    @classmethod
    def random(cls, obs_dim: int, act_dim: int, width: int = 128, seed: int = 0, env_id: str = "",
               rows: int | None = ROWS) -> MLPPolicy:
        """A random actor of the exported layout: 2 x (Linear, LayerNorm, ReLU) of ``width``, Linear, tanh.

        Actions in [-1, 1]; for tests and benchmarks.
        """
        rng = np.random.default_rng(seed)
        meta = {"name": f"random-2x{width}", "env_id": env_id, "env_kwargs": {}, "obs_dim": obs_dim,
                "act_dim": act_dim, "obs_clip": 10.0}
        arrays = {"meta": json.dumps(meta), "obs_mean": rng.normal(size=obs_dim) * 0.1,
                  "obs_std": rng.uniform(0.5, 2.0, obs_dim), "act_low": -np.ones(act_dim),
                  "act_high": np.ones(act_dim)}
        sizes, i = [obs_dim, width, width, act_dim], 0
        for k, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
            arrays[f"layer{i:02d}_weight"] = (rng.normal(size=(b, a)) / np.sqrt(a)).astype(np.float32)
            arrays[f"layer{i:02d}_bias"] = (rng.normal(size=b) * 0.1).astype(np.float32)
            if k < len(sizes) - 2:  # LayerNorm at i + 1, ReLU (no parameters) at i + 2
                arrays[f"layer{i + 1:02d}_weight"] = rng.uniform(0.5, 1.5, b).astype(np.float32)
                arrays[f"layer{i + 1:02d}_bias"] = (rng.normal(size=b) * 0.1).astype(np.float32)
            i += 3
        return cls(arrays, rows=rows)


def load_npz(path, name: str | None = None, rows: int | None = ROWS) -> MLPPolicy:
    """The :class:`MLPPolicy` stored in ``path`` (an exported ``.npz``)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"policy file {path} does not exist")
    with np.load(path, allow_pickle=False) as z:
        return MLPPolicy({k: z[k] for k in z.files}, name=name, rows=rows)
