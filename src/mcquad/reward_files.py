"""Reward trajectories recorded elsewhere, read into a TrajectorySet (``mcquad import-rewards``).

Formats, by file suffix:

- ``.npy``: a 2-D float array ``(S, L_max)``, one trajectory per row, NaN-padded at the end
  (a row's rewards are its values before the first NaN; a NaN followed by a number is ragged);
- ``.npz``: ``rewards`` (sum L_s,) concatenated, with either ``lengths`` (S,) or ``offsets`` (S + 1,);
- ``.parquet`` / ``.csv``: long form, one row per sample with columns ``episode``, ``reward`` and
  ``step`` (0, 1, 2, ... per episode, in any row order) or ``time`` (equally spaced per episode;
  their spacing becomes ``dt`` unless ``dt`` is given).  Episodes are ordered by their ``episode`` value.

Every reward must be finite, and every row of a long-form file needs an episode and a step or
time (a row without one is refused, not dropped).  A file without trajectories, a step missing
inside an episode, a repeated step, unequal time spacing and an empty episode are errors naming
the file or the episode.  Seeds are ``0 .. S-1`` (the files
carry no reset seeds); ``meta["source"]`` names the file.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from .errors import DataError, InvalidArgument
from .memory import check_memory
from .trajectories import TrajectorySet


def _check_declared(path: Path, nbytes: float, what: str) -> None:
    """Refuse a file whose declared contents (``nbytes`` as read) would not fit in memory three times over
    (the arrays, their float64 copy, the set), before reading it: a small compressed file can declare
    terabytes."""
    check_memory(3 * nbytes, f"{str(path)!r} ({what})", "split the file into smaller ones")


def _finite(rewards: np.ndarray, where: str) -> None:
    bad = np.flatnonzero(~np.isfinite(rewards))
    if bad.size:
        raise DataError(f"{where}: reward {int(bad[0])} is {float(rewards[bad[0]])!r}; every reward must be finite")


def _from_npy(path: Path) -> tuple[list[np.ndarray], float | None]:
    try:
        a = np.load(path, allow_pickle=False)
    except Exception as e:
        raise DataError(f"cannot read {str(path)!r}: {e}") from None
    if a.ndim != 2 or a.dtype.kind not in "fiu":
        raise DataError(
            f"{str(path)!r}: expected a 2-D float array (S, L_max), NaN-padded; got {a.dtype} {a.shape}"
        )
    a = a.astype(np.float64)
    out = []
    for s, row in enumerate(a):
        nan = np.isnan(row)
        L = int(np.argmax(nan)) if nan.any() else len(row)
        if nan[L:].size and not nan[L:].all():
            raise DataError(
                f"{str(path)!r}: row {s} is ragged (a number after the NaN padding at column {L})"
            )
        if L == 0:
            raise DataError(f"{str(path)!r}: row {s} is empty (NaN from the first column)")
        _finite(row[:L], f"{str(path)!r} row {s}")
        out.append(row[:L])
    return out, None


def _from_npz(path: Path) -> tuple[list[np.ndarray], float | None]:
    try:
        with zipfile.ZipFile(path) as zf:
            size = sum(i.file_size for i in zf.infolist())
    except (OSError, zipfile.BadZipFile) as e:
        raise DataError(f"cannot read {str(path)!r}: {e}") from None
    _check_declared(path, size, f"{size:,} bytes of arrays once decompressed")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as e:
        raise DataError(f"cannot read {str(path)!r}: {e}") from None
    if "rewards" not in arrays or ("lengths" in arrays) == ("offsets" in arrays):
        raise DataError(
            f"{str(path)!r}: expected arrays 'rewards' and one of 'lengths' or 'offsets', "
            f"got {sorted(arrays)}"
        )
    r = arrays["rewards"]
    if r.ndim != 1 or r.dtype.kind not in "fiu":
        raise DataError(f"{str(path)!r}: 'rewards' must be a 1-D float array, got {r.dtype} {r.shape}")
    r = r.astype(np.float64)
    if "lengths" in arrays:
        lengths = arrays["lengths"]
        if lengths.ndim != 1 or lengths.dtype.kind not in "iu":
            raise DataError(f"{str(path)!r}: 'lengths' must be a 1-D integer array")
        offsets = np.concatenate([[0], np.cumsum(lengths)])
    else:
        offsets = arrays["offsets"]
        if offsets.ndim != 1 or offsets.dtype.kind not in "iu":
            raise DataError(f"{str(path)!r}: 'offsets' must be a 1-D integer array")
    if len(offsets) < 2 or offsets[0] != 0 or offsets[-1] != len(r) or np.any(np.diff(offsets) < 1):
        raise DataError(
            f"{str(path)!r}: lengths/offsets do not split the {len(r)} rewards into non-empty "
            "trajectories (offsets must start at 0, increase, and end at len(rewards))"
        )
    _finite(r, str(path))
    return [r[offsets[s] : offsets[s + 1]] for s in range(len(offsets) - 1)], None


def _from_long(path: Path) -> tuple[list[np.ndarray], float | None]:
    import pandas as pd

    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        try:
            md = pq.ParquetFile(path).metadata
        except Exception as e:
            raise DataError(f"cannot read {str(path)!r}: {e}") from None
        _check_declared(path, 16 * md.num_rows * max(md.num_columns, 1), f"{md.num_rows:,} rows")
    try:
        df = pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)
    except Exception as e:
        raise DataError(f"cannot read {str(path)!r}: {e}") from None
    cols = set(df.columns)
    if not {"episode", "reward"} <= cols or ("step" in cols) == ("time" in cols):
        raise DataError(
            f"{str(path)!r}: expected columns episode, reward and one of step or time; "
            f"got {', '.join(map(str, df.columns))}"
        )
    key = "step" if "step" in cols else "time"
    for col in ("episode", key):
        missing = np.flatnonzero(df[col].isna().to_numpy())
        if missing.size:  # groupby would drop such rows silently
            raise DataError(f"{str(path)!r}: row {int(missing[0]) + 1} has no {col} ({missing.size} such rows); "
                            f"every row needs an episode and a {key}")
    try:
        rewards = df["reward"].to_numpy(np.float64)
        order = df[key].to_numpy(np.float64)
    except (TypeError, ValueError) as e:
        raise DataError(f"{str(path)!r}: reward and {key} must be numbers ({e})") from None
    out, spacing = [], []
    for ep, idx in df.groupby("episode", sort=True).indices.items():
        ep = ep.item() if isinstance(ep, np.generic) else ep  # named as written: 0, not np.int64(0)
        k = idx[np.argsort(order[idx], kind="stable")]
        x = order[k]
        if key == "step":
            if not np.array_equal(x, np.arange(len(x))):
                raise DataError(
                    f"{str(path)!r}: episode {ep!r} has steps {_show(x)}; expected 0, 1, ..., "
                    f"{len(x) - 1} (a step missing or repeated)"
                )
        elif len(x) > 1:
            d = np.diff(x)
            if not (d > 0).all() or not np.allclose(d, d[0], rtol=1e-6, atol=0):
                raise DataError(f"{str(path)!r}: episode {ep!r} has unequally spaced or repeated times")
            spacing.append(float(d[0]))
        _finite(rewards[k], f"{str(path)!r} episode {ep!r}")
        out.append(rewards[k])
    if not out:
        raise DataError(f"{str(path)!r} holds no rows")
    if spacing and not np.allclose(spacing, spacing[0], rtol=1e-6, atol=0):
        raise DataError(f"{str(path)!r}: episodes have different time spacings")
    return out, (spacing[0] if spacing else None)


def _show(x) -> str:
    x = x.tolist()
    return ", ".join(f"{v:g}" for v in x[:6]) + (", ..." if len(x) > 6 else "")


def read_rewards(path, *, dt: float | None = None) -> TrajectorySet:
    """The reward trajectories in ``path`` (see the module docstring) as an in-memory TrajectorySet.

    dt : time between samples (default: the time column's spacing, else 1.0, time in steps).
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"no file {str(path)!r}")
    readers = {".npy": _from_npy, ".npz": _from_npz, ".parquet": _from_long, ".csv": _from_long}
    if path.suffix not in readers:
        raise InvalidArgument(f"{str(path)!r}: unknown format {path.suffix!r}; expected {', '.join(readers)}")
    if dt is not None and not (np.isfinite(dt) and dt > 0):
        raise InvalidArgument(f"dt must be a positive finite number, got {dt!r}")
    trajectories, spacing = readers[path.suffix](path)
    if not trajectories:
        raise DataError(f"{str(path)!r} holds no trajectories (a set needs at least one)")
    dt = dt if dt is not None else (spacing or 1.0)
    return TrajectorySet.from_list(trajectories, dt=dt, meta={"source": str(path), "env_id": path.stem})
