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


class MLPPolicy:
    """``policy(obs (batch, obs_dim), t=None) -> actions (batch, act_dim)`` in the
    env's action range; the policy is time-invariant and ignores ``t``.

    Attributes: ``name``, ``env_id`` (Gymnasium v5 id), ``env_kwargs``,
    ``obs_dim``, ``act_dim``, ``meta`` (everything stored with the weights).
    """

    def __init__(self, arrays: dict, name: str | None = None):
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

    def __call__(self, obs, t=None):
        x = np.asarray(obs, np.float64)
        if x.ndim != 2 or x.shape[1] != self.obs_dim:
            raise InvalidArgument(f"obs must have shape (batch, {self.obs_dim}), got {x.shape}")
        x = np.clip((x - self.mean) / self.std, -self.clip, self.clip).astype(np.float32)
        # In place, in the order of the formulas: (x - mu) / sqrt(var + eps) * w + b, then ReLU.
        # This runs every fine step of a collection, on the whole batch.
        for w, b in self.layers:
            if w.ndim == 2:  # stored transposed: (in, out)
                x = x @ w
                x += b
            else:  # LayerNorm then ReLU
                x -= x.mean(1, keepdims=True)
                var = np.square(x).mean(1, keepdims=True)
                var += _LN_EPS
                x /= np.sqrt(var)
                x *= w
                x += b
                np.maximum(x, 0.0, out=x)
        u = np.tanh(x.astype(np.float64))
        return self.low + (u + 1.0) * 0.5 * (self.high - self.low)

    def __repr__(self):
        return f"MLPPolicy({self.name!r}, env_id={self.env_id!r}, obs_dim={self.obs_dim}, act_dim={self.act_dim})"


def load_npz(path, name: str | None = None) -> MLPPolicy:
    """The :class:`MLPPolicy` stored in ``path`` (an exported ``.npz``)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"policy file {path} does not exist")
    with np.load(path, allow_pickle=False) as z:
        return MLPPolicy({k: z[k] for k in z.files}, name=name)
