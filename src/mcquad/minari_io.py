"""TrajectorySets as Minari datasets (HDF5, written with ``create_dataset_from_buffers``, no jax).

A TrajectorySet holds reward rates only, so this is what an exported dataset
contains (one Minari episode per start state, in the set's order):

- ``rewards``: (L_s,) the set's rewards, bit for bit in their own dtype;
- ``observations``: (L_s + 1, 1) float64, the sample time ``t_i = i * dt`` of
  each step (the fine time grid; the last one is the time after the final
  step, as Minari wants one observation more than rewards).  The env's real
  states were never kept, so no state is claimed;
- ``actions``: (L_s,) zeros of the placeholder space ``Discrete(1)``: actions
  were not recorded either;
- ``terminations`` / ``truncations``: only the last step can be true; an
  episode shorter than the horizon (the spec's, else the longest in the set)
  terminated, one reaching it was truncated;
- the episode ``seed`` is the start state's reset seed.

Because the spaces are these placeholders, not the env's, no ``env`` spec is
given to Minari; the env is named in the metadata instead.  The dataset's
metadata key ``"mcquad"`` holds ``format``, ``dt``, the time grid
(``time_grid = {"start": 0.0, "step": dt, "unit": ...}``), ``env_id``,
``env_kwargs``, ``policy``, ``seeds`` and the whole TrajectorySet ``meta``, so
:func:`import_minari` gives back the same rewards and metadata; its ``sha256`` covers
that metadata and the rewards' bytes, so a dataset edited after export (a ``dt``, a
seed, a reward) is refused on import.  Datasets live
under ``MINARI_DATASETS_PATH`` (default ``~/.minari/datasets``), as Minari decides.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import warnings
from pathlib import Path

import numpy as np

from .errors import DataError, InvalidArgument, OutputExists
from .outputs import check_replaceable, is_empty_dir
from .trajectories import TrajectorySet

META_KEY = "mcquad"
MINARI_FORMAT = "mcquad.TrajectorySet/minari-2"  # minari-1: the same without the checksum
_FORMATS = ("mcquad.TrajectorySet/minari-1", MINARI_FORMAT)
_BATCH = 256
_ID = re.compile(r"^(?:[\w.-]+/)?(?:[\w.-]+/)?[\w.-]+-v\d+$")


def _minari():
    try:
        import minari
        from minari.data_collector import EpisodeBuffer
    except ImportError as e:
        raise InvalidArgument(f"Minari export/import needs {e.name or 'minari'}: "
                              "pip install \"mcquad[minari]\"") from None
    return minari, EpisodeBuffer


def _check_id(dataset_id: str) -> str:
    """``dataset_id`` if it is a Minari id whose parts are plain names (no ``.``/``..``, nothing hidden or
    absolute), so the dataset's directory lies inside ``MINARI_DATASETS_PATH``; else InvalidArgument."""
    if (not isinstance(dataset_id, str) or not _ID.match(dataset_id)
            or any(c.startswith(".") for c in dataset_id.split("/"))):
        raise InvalidArgument(f"dataset_id must look like NAMESPACE/ENV/NAME-v0, each part a plain name "
                              f"(no '.', '..' or leading dot), got {dataset_id!r}")
    return dataset_id


def _dataset_dir(dataset_id: str) -> Path:
    """The directory Minari keeps ``dataset_id`` in, checked to lie inside the datasets directory."""
    from minari.storage import get_dataset_path

    root = Path(get_dataset_path()).resolve()
    path = Path(get_dataset_path(dataset_id))
    if not path.resolve().is_relative_to(root) or path.resolve() == root:
        raise InvalidArgument(f"dataset_id {dataset_id!r} leads outside the Minari datasets directory {str(root)!r}")
    return path


def _written_by_mcquad(path: Path, dataset_id: str) -> bool:
    """True if the Minari dataset at ``path`` is ``dataset_id`` as :func:`export_minari` wrote it, and
    holds nothing else at its top (Minari's own ``data`` folder only)."""
    from minari.dataset.minari_storage import MinariStorage

    try:
        if sorted(p.name for p in path.iterdir()) != ["data"]:
            return False
        raw = MinariStorage.read_raw_metadata(str(path / "data"))
    except Exception:  # unreadable: not provably ours, so never deleted
        return False
    info = raw.get(META_KEY) if isinstance(raw, dict) else None
    if isinstance(info, str):
        with contextlib.suppress(ValueError):
            info = json.loads(info)
    return (isinstance(info, dict) and info.get("format") in _FORMATS
            and raw.get("dataset_id") == dataset_id)


def _digest(info: dict, rewards: np.ndarray) -> str:
    """sha256 of mcquad's metadata (its canonical JSON, less this digest) and of the rewards' bytes, so that
    a hand-edited ``dt`` or reward is refused on import, as a set's own checksums refuse it."""
    h = hashlib.sha256(json.dumps({k: v for k, v in info.items() if k != "sha256"}, sort_keys=True,
                                  default=_json_default).encode())
    h.update(np.ascontiguousarray(rewards).tobytes())
    return h.hexdigest()


def _time_unit(ts: TrajectorySet) -> str:
    return "fine steps" if ts.dt == 1.0 else "seconds"


def export_minari(trajectories, dataset_id: str, *, force: bool = False, description: str | None = None):
    """Write a TrajectorySet (or the path of one) as the local Minari dataset ``dataset_id``.

    Raises :class:`OutputExists` if the dataset exists and ``force`` is false
    (with ``force`` it is replaced, but only if mcquad's export wrote it: a dataset
    of anyone else's is never deleted).  ``dataset_id`` must be made of plain
    names, so the dataset's directory lies inside ``MINARI_DATASETS_PATH``.
    Returns the ``minari.MinariDataset``.
    """
    minari, EpisodeBuffer = _minari()
    import gymnasium as gym

    dataset_id = _check_id(dataset_id)
    path = _dataset_dir(dataset_id)
    ts = trajectories if isinstance(trajectories, TrajectorySet) else TrajectorySet.load(trajectories)
    if os.path.lexists(path):
        if not force:
            raise OutputExists(f"Minari dataset {dataset_id!r} already exists at {str(path)!r} "
                               "(use --force to replace it)")
        if not _written_by_mcquad(path, dataset_id):
            raise OutputExists(f"{str(path)!r} (Minari dataset {dataset_id!r}) was not written by mcquad's "
                               "export-minari, or holds other files; it is never replaced, --force or not")
    meta = {k: v for k, v in ts.meta.items() if k not in ("sha256", "meta_sha256")}  # recomputed when re-saved
    spec = meta.get("spec") if isinstance(meta.get("spec"), dict) else {}
    lengths = ts.lengths
    horizon = spec.get("horizon") or meta.get("horizon") or int(lengths.max())

    def buffers(lo, hi):
        out = []
        for s in range(lo, hi):
            r = np.asarray(ts[s])
            L = len(r)
            terminated, truncated = np.zeros(L, dtype=bool), np.zeros(L, dtype=bool)
            (truncated if L >= horizon else terminated)[-1] = True
            out.append(EpisodeBuffer(
                id=s, seed=int(ts.seeds[s]),
                observations=(np.arange(L + 1, dtype=np.float64) * ts.dt)[:, None],
                actions=np.zeros(L, dtype=np.int64), rewards=r, terminations=terminated,
                truncations=truncated, infos={}))
        return out

    info = {"format": MINARI_FORMAT, "dt": ts.dt,
            "time_grid": {"start": 0.0, "step": ts.dt, "unit": _time_unit(ts)},
            "fine_dt_seconds": meta.get("fine_dt_seconds"), "env_id": meta.get("env_id"),
            "env_kwargs": meta.get("env_kwargs", {}), "policy": meta.get("policy"),
            "seeds": [int(x) for x in ts.seeds], "reward_dtype": str(ts.rewards.dtype),
            "meta": json.loads(json.dumps(meta, default=_json_default))}
    info["sha256"] = _digest(info, ts.rewards)
    if os.path.lexists(path):  # checked above: mcquad's own export, replaced with force
        shutil.rmtree(path)
    try:
        ds = _write_dataset(minari, gym, dataset_id, ts, buffers, meta, description, info)
    except BaseException as e:
        shutil.rmtree(path, ignore_errors=True)  # absent before this call (or mcquad's, replaced)
        if isinstance(e, (ValueError, OSError)) and not isinstance(e, InvalidArgument):
            raise InvalidArgument(f"cannot write Minari dataset {dataset_id!r}: {e}") from None
        raise
    return ds


def _write_dataset(minari, gym, dataset_id, ts, buffers, meta, description, info):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # Minari nags about author/permalink/env spec
        # written in batches of episodes, so memory stays bounded for large sets
        ds = minari.create_dataset_from_buffers(
            dataset_id, buffers(0, min(_BATCH, len(ts))),
            observation_space=gym.spaces.Box(0.0, np.inf, shape=(1,), dtype=np.float64),
            action_space=gym.spaces.Discrete(1), algorithm_name=str(meta.get("policy") or "unknown"),
            description=description or (f"mcquad reward trajectories of {meta.get('policy')!r} in "
                                        f"{meta.get('env_id')!r}; observations are sample times, not states"))
        for lo in range(_BATCH, len(ts), _BATCH):
            ds.storage.update_episodes(buffers(lo, min(lo + _BATCH, len(ts))))
    ds.storage.update_metadata({META_KEY: info})
    return minari.load_dataset(dataset_id)  # afresh: a MinariDataset does not see episodes added after it


def import_minari(dataset_id: str, out=None, *, force: bool = False) -> TrajectorySet:
    """Read the local Minari dataset ``dataset_id`` into a TrajectorySet (saved to ``out`` if given).

    A dataset exported by mcquad gives back its rewards, seeds, ``dt`` and
    ``meta``; any other Minari dataset gives its episode rewards with
    ``dt = 1`` and the Minari metadata under ``meta["minari"]``.  Raises
    :class:`DataError` for a missing or unreadable dataset and
    :class:`OutputExists` if ``out`` exists and ``force`` is false.
    """
    minari, _ = _minari()
    dataset_id = _check_id(dataset_id)
    if out is not None:
        check_replaceable(out, "trajectory-set")  # a file or a directory mcquad did not write: never
        if Path(out).exists() and not is_empty_dir(out) and not force:
            raise OutputExists(f"output {str(out)!r} already exists (use --force to replace it)")
    if dataset_id not in minari.list_local_datasets():
        raise DataError(f"no local Minari dataset {dataset_id!r} (datasets live in MINARI_DATASETS_PATH)")
    try:
        ds = minari.load_dataset(dataset_id)
        episodes = list(ds.iterate_episodes())
        raw = ds.storage.metadata
    except (OSError, ValueError, KeyError, AssertionError) as e:
        raise DataError(f"cannot read Minari dataset {dataset_id!r}: {e}") from None
    if not episodes:
        raise DataError(f"Minari dataset {dataset_id!r} has no episodes")
    info = raw.get(META_KEY)
    rewards = [np.asarray(ep.rewards) for ep in episodes]
    if isinstance(info, dict) and info.get("format") in _FORMATS:
        try:
            dtype = np.dtype(info["reward_dtype"])
            seeds, dt, meta = info["seeds"], info["dt"], info["meta"]
        except (KeyError, TypeError) as e:
            raise DataError(f"Minari dataset {dataset_id!r}: mcquad's metadata lacks {e}") from None
        if info["format"] == MINARI_FORMAT and (
                dtype.kind != "f" or info.get("sha256") != _digest(info, np.concatenate(rewards).astype(dtype))):
            raise DataError(f"Minari dataset {dataset_id!r} fails its checksum: its rewards or mcquad's metadata "
                            "(dt, seeds, ...) were changed after export")
        if not isinstance(seeds, list) or len(seeds) != len(rewards):
            raise DataError(f"Minari dataset {dataset_id!r}: {len(rewards)} episodes but seeds {seeds!r:.40}")
    else:
        dtype = np.result_type(*[r.dtype for r in rewards], np.float32)
        seeds = [int(getattr(ep, "seed", None) or i) for i, ep in enumerate(episodes)]
        dt = 1.0
        meta = {"minari": {k: v for k, v in raw.items() if isinstance(v, (str, int, float, bool, list))},
                "minari_dataset_id": dataset_id}
    try:
        ts = TrajectorySet.from_list(rewards, seeds=np.asarray(seeds, dtype=np.int64), dt=dt, meta=meta,
                                     dtype=dtype)
    except InvalidArgument as e:
        raise DataError(f"Minari dataset {dataset_id!r} does not form a trajectory set: {e}") from None
    if out is not None:
        ts.save(out, overwrite=True)  # checked above: absent, empty, or an mcquad set replaced with force
        ts = TrajectorySet.load(out)
    return ts


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
