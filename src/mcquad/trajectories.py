"""TrajectorySet: ragged reward trajectories plus metadata, saved atomically.

On disk a set is a directory::

    rewards.npy   (sum L_s,) float64 or float32, all trajectories concatenated
    offsets.npy   (S + 1,) int64, trajectory s is rewards[offsets[s]:offsets[s+1]]
    seeds.npy     (S,) int64, the reset seed of each start state
    meta.json     format version, dt, env id/kwargs, policy, versions, created-at,
                  the sha256 of each array file, and ``meta_sha256``: the sha256 of
                  meta.json's own content (all keys but this one, as canonical JSON)

Every byte a load reads is under a checksum: the arrays under ``sha256``, the
metadata (``dt`` above all, which scales every value) under ``meta_sha256``.
The keys mcquad reads back are checked against a schema too (``format_version``
an integer, ``dt`` a positive finite number, ``n_trajectories`` the number of
seeds, ``dtype`` the rewards' dtype), so a set that claims what it does not
hold is a :class:`DataError`.  Version 1 sets (written before ``meta_sha256``)
are still read, with the schema checked.

The directory is written under a temporary name and renamed into place, so a
crash never leaves a half-written set that looks whole.  Arrays are memory
mapped on load and their checksums verified.  Nothing is unpickled.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import shutil
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import DataError, InvalidArgument, OutputExists
from .outputs import check_replaceable, mark

FORMAT = "mcquad.TrajectorySet"
FORMAT_VERSION = 2
READ_VERSIONS = (1, 2)  # version 1: no meta_sha256
_ARRAYS = ("rewards", "offsets", "seeds")


def _sha256(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()  # through one fixed 256 KB buffer


def _canonical_sha256(meta: dict) -> str:
    """sha256 of ``meta`` without ``meta_sha256``, as sorted, compact, ASCII JSON."""
    body = {k: v for k, v in meta.items() if k != "meta_sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()


def seal_meta(meta: dict) -> dict:
    """``meta`` as JSON reads it back, with ``meta_sha256`` set to the checksum of the rest."""
    meta = json.loads(json.dumps({k: v for k, v in meta.items() if k != "meta_sha256"}, default=_json_default))
    meta["meta_sha256"] = _canonical_sha256(meta)
    return meta


def _check_meta(root: Path, meta: dict) -> None:
    """Raise DataError unless ``meta`` (already known to name the format) is sealed and well typed."""
    where = repr(str(root / "meta.json"))
    version = meta.get("format_version")
    if type(version) is not int or version not in READ_VERSIONS:
        raise DataError(f"{str(root)!r} has format version {version!r}; "
                        f"this mcquad reads versions {', '.join(map(str, READ_VERSIONS))}")
    if version >= 2 and meta.get("meta_sha256") != _canonical_sha256(meta):
        raise DataError(f"checksum mismatch for {where}: the metadata (dt, spec, ...) was modified or is "
                        "corrupt")
    dt = meta.get("dt")
    if type(dt) not in (int, float) or not (np.isfinite(dt) and dt > 0):
        raise DataError(f"{where}: dt must be a positive finite number, got {dt!r}")
    n = meta.get("n_trajectories")
    if type(n) is not int or n < 1:
        raise DataError(f"{where}: n_trajectories must be a positive integer, got {n!r}")
    if not isinstance(meta.get("sha256"), dict) or not all(
            isinstance(meta["sha256"].get(a), str) for a in _ARRAYS):
        raise DataError(f"{where}: sha256 must map {', '.join(_ARRAYS)} to their checksums")
    if "dtype" in meta and not isinstance(meta["dtype"], str):
        raise DataError(f"{where}: dtype must be a string, got {meta['dtype']!r}")


def package_versions() -> dict[str, str]:
    """Versions of the packages that shape the numbers a run produces."""
    from importlib import metadata

    out = {}
    for name in ("mcquad", "numpy", "scipy", "numba", "gymnasium", "mujoco"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return out


def atomic_replace_dir(tmp: Path, final: Path) -> None:
    """Move the finished directory ``tmp`` to ``final``, replacing any old one.

    The old directory is first renamed aside, so ``final`` is always either the
    old complete set or the new complete set, never a mixture.
    """
    if final.exists():
        trash = final.with_name(f".{final.name}.old-{uuid.uuid4().hex[:8]}")
        os.replace(final, trash)
        os.replace(tmp, final)
        shutil.rmtree(trash, ignore_errors=True)
    else:
        os.replace(tmp, final)


class TrajectorySet:
    """An immutable collection of S reward trajectories of possibly different lengths.

    Parameters
    ----------
    rewards : (sum L_s,) array, concatenated reward rates, trajectory ``s`` at
        times ``t_i = i * dt`` for ``i < L_s``.
    offsets : (S + 1,) int64 array, starts of each trajectory in ``rewards``.
    seeds : (S,) int64 array, reset seed of each start state.
    dt : float, time between samples (1.0 = time measured in fine steps).
    meta : dict, JSON-serialisable description (env id, kwargs, policy, ...).
    """

    def __init__(self, rewards, offsets, seeds, dt: float = 1.0, meta: dict | None = None):
        rewards = np.asarray(rewards)
        offsets = np.asarray(offsets, dtype=np.int64)
        seeds = np.asarray(seeds, dtype=np.int64)
        if rewards.ndim != 1 or rewards.dtype.kind != "f":
            raise InvalidArgument("rewards must be a 1-D float array")
        _check_layout(len(rewards), offsets, seeds, dt)
        self.rewards = rewards
        self.offsets = offsets
        self.seeds = seeds
        self.dt = float(dt)
        self.meta = dict(meta or {})
        self._mapped = None  # the read-only memory map load() gave (see rewards_known_finite)
        self._finite = False

    # -- construction -------------------------------------------------------------
    @classmethod
    def from_list(cls, trajectories: Sequence[np.ndarray], seeds=None, dt: float = 1.0,
                  meta: dict | None = None, dtype=np.float64) -> TrajectorySet:
        """Build a set from a list of 1-D reward arrays."""
        if isinstance(trajectories, np.ndarray) and trajectories.ndim == 1 and trajectories.dtype != object:
            raise InvalidArgument("trajectories must be a sequence of 1-D reward arrays, got one 1-D array "
                                  "(for a single trajectory pass [rewards])")
        trajectories = [np.asarray(r, dtype=dtype) for r in trajectories]
        for s, r in enumerate(trajectories):
            if r.ndim != 1:
                raise InvalidArgument(f"trajectories[{s}] must be 1-D, got shape {r.shape}")
        lengths = np.array([len(r) for r in trajectories], dtype=np.int64)
        offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
        rewards = np.concatenate(trajectories) if trajectories else np.zeros(0, dtype)
        if seeds is None:
            seeds = np.arange(len(trajectories), dtype=np.int64)
        return cls(rewards, offsets, seeds, dt=dt, meta=meta)

    # -- access ---------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.offsets) - 1

    def __getitem__(self, i: int) -> np.ndarray:
        """The 1-D rewards of start ``i`` (a view, read-only when memory mapped)."""
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"trajectory index {i} out of range for {n} trajectories")
        i %= n
        return self.rewards[self.offsets[i]:self.offsets[i + 1]]

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    @property
    def lengths(self) -> np.ndarray:
        """(S,) int64 number of samples L_s of each trajectory."""
        return np.diff(self.offsets)

    @property
    def rewards_known_finite(self) -> bool:
        """True when the rewards are finite and cannot change: a read-only memory map (as :meth:`load`
        gives, checksums verified) scanned once, on first access.  False for rewards held in memory
        (they may be modified), which readers such as :mod:`mcquad.quadrature` then scan themselves.
        """
        r = self.rewards
        if r is not self._mapped:  # in memory, or replaced since load
            return False
        if not self._finite:
            self._finite = all(np.isfinite(r[a:a + _CHUNK]).all() for a in range(0, r.shape[0], _CHUNK))
        return self._finite

    def __repr__(self) -> str:
        env = self.meta.get("env_id", "?")
        return (f"TrajectorySet(env={env!r}, n={len(self)}, dt={self.dt}, "
                f"max_len={self.lengths.max(initial=0)})")

    # -- files ------------------------------------------------------------------------
    def save(self, path, *, overwrite: bool = False) -> Path:
        """Write the set to directory ``path`` atomically (temporary name, then rename).

        Raises :class:`OutputExists` if ``path`` exists and ``overwrite`` is false.
        """
        self.meta = write_set(path, [self.rewards], self.offsets, self.seeds, dt=self.dt, meta=self.meta,
                              dtype=self.rewards.dtype, overwrite=overwrite)
        return Path(path)

    @classmethod
    def load(cls, path, *, verify: bool = True, mmap: bool = True) -> TrajectorySet:
        """Load a set saved by :meth:`save`; checksums are verified unless ``verify=False``.

        Raises :class:`DataError` naming the problem when the directory is
        missing, of another format version, truncated or corrupt.
        """
        root = Path(path)
        if not root.is_dir():
            raise DataError(f"no trajectory set at {str(root)!r}")
        try:
            with open(root / "meta.json") as f:
                meta = json.load(f)
        except FileNotFoundError:
            raise DataError(f"{str(root)!r} is not a trajectory set (no meta.json)") from None
        except (json.JSONDecodeError, UnicodeDecodeError, OSError) as e:
            raise DataError(f"{str(root / 'meta.json')!r} is corrupt: {e}") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            fmt = meta.get("format") if isinstance(meta, dict) else None
            raise DataError(f"{str(root)!r} is not a trajectory set (format {fmt!r})")
        _check_meta(root, meta)
        arrays = {}
        for name in _ARRAYS:
            f = root / f"{name}.npy"
            if not f.is_file():
                raise DataError(f"{str(root)!r} is missing {name}.npy")
            sha = meta.get("sha256")
            if verify and (not isinstance(sha, dict) or _sha256(f) != sha.get(name)):
                raise DataError(f"checksum mismatch for {str(f)!r}: the file is corrupt or was modified")
            try:
                arrays[name] = np.load(f, mmap_mode="r" if mmap else None, allow_pickle=False)
            except Exception as e:  # a damaged header: numpy raises ValueError, SyntaxError, TokenError, ...
                raise DataError(f"cannot read {str(f)!r}: {e}") from None
        for name in ("offsets", "seeds"):
            if arrays[name].dtype.kind not in "iu":  # never cast floats/complex to indices silently
                raise DataError(f"{str(root / (name + '.npy'))!r} holds {arrays[name].dtype}, not integers")
        try:
            ts = cls(arrays["rewards"], np.asarray(arrays["offsets"]), np.asarray(arrays["seeds"]),
                     dt=meta["dt"], meta=meta)
        except (InvalidArgument, TypeError, ValueError) as e:  # e.g. an array of the wrong kind
            raise DataError(f"{str(root)!r} is inconsistent: {e}") from None
        if meta["n_trajectories"] != len(ts):
            raise DataError(f"{str(root)!r} is inconsistent: meta.json says {meta['n_trajectories']} "
                            f"trajectories, the arrays hold {len(ts)}")
        if meta.get("dtype", str(ts.rewards.dtype)) != str(ts.rewards.dtype):
            raise DataError(f"{str(root)!r} is inconsistent: meta.json says dtype {meta['dtype']!r}, "
                            f"rewards.npy holds {ts.rewards.dtype}")
        if mmap:
            ts._mapped = ts.rewards
        return ts

    def subset(self, index) -> TrajectorySet:
        """A new in-memory set holding the trajectories ``index`` (array of ints)."""
        index = np.asarray(index, dtype=np.int64)
        return TrajectorySet.from_list([self[int(i)] for i in index], seeds=self.seeds[index],
                                       dt=self.dt, meta=self.meta, dtype=self.rewards.dtype)

    def map_rewards(self, fn, meta_update: dict | None = None) -> TrajectorySet:
        """A new set whose concatenated rewards are ``fn(rewards, offsets)`` (same shape)."""
        new = np.asarray(fn(np.asarray(self.rewards), self.offsets))
        meta = {k: v for k, v in self.meta.items() if k not in ("sha256", "meta_sha256", "created_at")}
        meta.update(meta_update or {})
        return TrajectorySet(new, self.offsets, self.seeds, dt=self.dt, meta=meta)


_CHUNK = 1 << 18  # rewards scanned in chunks: no temporary as large as a memory-mapped set


def _check_layout(n_rewards: int, offsets: np.ndarray, seeds: np.ndarray, dt) -> None:
    """Raise InvalidArgument unless offsets (S + 1,) split n_rewards into S non-empty runs, one seed each."""
    if offsets.ndim != 1 or len(offsets) < 1 or offsets[0] != 0 or offsets[-1] != n_rewards:
        raise InvalidArgument("offsets must start at 0 and end at len(rewards)")
    if np.any(np.diff(offsets) < 1):
        raise InvalidArgument("offsets: every trajectory needs at least one reward")
    if seeds.shape != (len(offsets) - 1,):
        raise InvalidArgument(f"seeds must have shape ({len(offsets) - 1},), got {seeds.shape}")
    if not (np.isfinite(dt) and dt > 0):
        raise InvalidArgument(f"dt must be a positive finite number, got {dt!r}")


def write_set(path, reward_pieces, offsets, seeds, *, dt: float, meta: dict, dtype,
              overwrite: bool = False) -> dict:
    """Write a set whose rewards arrive in pieces, without holding them all in memory.

    ``reward_pieces`` is an iterable of 1-D arrays whose concatenation (cast to
    ``dtype``) is the set's ``rewards``; they are streamed to ``rewards.npy``
    (the same bytes ``np.save`` writes) one at a time, so a collection of
    10,000 starts never needs the whole set in memory.  ``offsets`` (S + 1,)
    and ``seeds`` (S,) are validated as by :class:`TrajectorySet`.  The
    directory appears atomically; returns the meta written to ``meta.json``.
    """
    offsets = np.asarray(offsets, dtype=np.int64)
    seeds = np.asarray(seeds, dtype=np.int64)
    dtype = np.dtype(dtype)
    if dtype.kind != "f":
        raise InvalidArgument(f"rewards must be floats, got dtype {dtype}")
    n_rewards = int(offsets[-1]) if offsets.ndim == 1 and len(offsets) else 0
    _check_layout(n_rewards, offsets, seeds, dt)
    if len(seeds) == 0:
        raise InvalidArgument("a set to save needs at least one trajectory, got none")
    final = Path(path)
    if os.path.lexists(final) and not overwrite:
        raise OutputExists(f"output {str(final)!r} already exists (use overwrite/--force to replace it)")
    check_replaceable(final, "trajectory-set")  # never a file or a directory mcquad did not write
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_name(f".{final.name}.tmp-{uuid.uuid4().hex[:8]}")
    tmp.mkdir()
    try:
        meta = dict(meta)
        meta.update(format=FORMAT, format_version=FORMAT_VERSION, dt=float(dt), n_trajectories=len(seeds),
                    dtype=str(dtype))
        meta.setdefault("created_at", _dt.datetime.now(_dt.UTC).isoformat())
        meta.setdefault("versions", package_versions())
        with open(tmp / "rewards.npy", "wb") as f:
            np.lib.format.write_array_header_1_0(f, {"descr": np.lib.format.dtype_to_descr(dtype),
                                                     "fortran_order": False, "shape": (n_rewards,)})
            written = 0
            for piece in reward_pieces:
                piece = np.ascontiguousarray(piece, dtype=dtype).reshape(-1)
                f.write(memoryview(piece).cast("B"))
                written += len(piece)
        if written != n_rewards:
            raise InvalidArgument(f"the reward pieces hold {written} rewards; offsets say {n_rewards}")
        np.save(tmp / "offsets.npy", offsets, allow_pickle=False)
        np.save(tmp / "seeds.npy", seeds, allow_pickle=False)
        meta["sha256"] = {name: _sha256(tmp / f"{name}.npy") for name in _ARRAYS}
        meta = seal_meta(meta)
        with open(tmp / "meta.json", "w") as f:
            json.dump(meta, f, indent=2, sort_keys=True)
            f.flush()
            os.fsync(f.fileno())
        mark(tmp, "trajectory-set")
        atomic_replace_dir(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return meta


def _json_default(o: Any):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def as_trajectory_list(trajectories) -> list[np.ndarray]:
    """A TrajectorySet or a sequence of 1-D arrays, as a list of 1-D arrays."""
    if isinstance(trajectories, TrajectorySet):
        return list(trajectories)
    return [np.asarray(r) for r in trajectories]
