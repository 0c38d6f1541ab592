"""Run a sweep: collect (or reuse) data, run every (env, method, parameter) job, gather results.

Layout of an output directory::

    .mcquad           marker: mcquad wrote this directory (and which figures/reports)
    run.json          what this directory holds (the spec and options); a rerun
                      with the same run resumes, a different one needs force
                      (unless the old one finished no job: then nothing is lost)
    data/             collected (and smoothed) TrajectorySets, reused when their spec matches
    parts/            one Parquet file per finished job, written atomically
    results.parquet   all rows, long format (DESIGN.md "Files")
    manifest.json     spec, versions, git revision, true values, timings

Each job recomputes its rows from keys alone (per-cell SeedSequences), so the
results do not depend on the engine, the number of workers or on resuming.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import os
import time
import uuid
from pathlib import Path

import numpy as np
import pandas as pd

from .. import quadrature as quad
from ..collect import collect, collection_spec
from ..engines import run_jobs
from ..errors import DataError, OutputExists
from ..estimator import budgeted_trials, interval, probe, reference_table, trial_generators
from ..outputs import (
    check_target,
    inside,
    is_empty_dir,
    kind_of,
    lock,
    made_dirs,
    mark,
    record,
    recorded,
    records_own_files,
    refuse_link,
)
from ..provenance import git_revision  # noqa: F401  (re-exported: the manifest's revision)
from ..trajectories import TrajectorySet, package_versions
from .methods import get_method
from .spec import EnvSpec, SweepSpec

RESULT_COLUMNS = ["env", "env_id", "method", "method_name", "rule", "accept", "param_name", "param",
                  "budget", "budget_multiplier", "trial", "estimate", "true_value", "abs_error",
                  "n_trajectories", "points_used", "feasible", "h_hat", "mean_points", "choice",
                  # the interval, beside the estimate (DESIGN.md "Intervals"): its parts, the default
                  # ("total") interval's coverage of the true value and the Student-t one's ("mc")
                  "std", "mc_half_width", "bias_estimate", "bias_se", "residual", "quad_term", "half_width",
                  "correction", "covers", "covers_mc", "probe_points", "level_bias"]


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:12]


def write_atomic(path: Path, write) -> None:
    """Call ``write(tmp_path)`` then rename to ``path``, so readers never see a partial file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{uuid.uuid4().hex[:8]}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


@contextlib.contextmanager
def locked(directory: Path):
    """Hold the exclusive lock of output ``directory``; OutputExists if another process holds it."""
    with lock(directory, wait=False):
        yield


# -- data ---------------------------------------------------------------------------------------

def env_data(env: EnvSpec, data_dir: Path, *, engine=None, n_jobs=None, address=None,
             progress=True, force: bool = False) -> Path:
    """Collect (or reuse) the data of ``env`` and smooth it if asked; returns the set's path.

    ``force`` recollects a cached set that is damaged (a valid one is always reused).
    """
    cspec = collection_spec(env.id, env.policy, env.n_starts, seed0=env.seed0, horizon=env.horizon,
                            env_kwargs=env.env_kwargs)
    raw = inside(data_dir, f"{env.label}-{_digest(cspec)}")
    collect(env.id, env.policy, env.n_starts, seed0=env.seed0, horizon=env.horizon,
            env_kwargs=env.env_kwargs, out=raw, engine=engine, n_jobs=n_jobs, address=address,
            progress=progress, force=force)
    base = raw
    if env.smoothing_degree:
        from ..smoothing import smooth_set

        base = raw.with_name(f"{raw.name}-smooth{env.smoothing_degree}")
        if not _is_set(base):
            smooth_set(TrajectorySet.load(raw), env.smoothing_degree).save(base, overwrite=True)
    if env.reward_noise:
        return noisy_set(base, env.reward_noise)
    return base


def _is_set(path: Path) -> bool:
    try:
        TrajectorySet.load(path)
        return True
    except (DataError, OSError):
        return False


def noisy_set(source: Path, std: float) -> Path:
    """The set at ``source`` with i.i.d. N(0, std²) observation noise on every reward sample.

    Saved beside it as ``<source>-noise<std>``; the noise is seeded from the source's
    name (which holds its spec digest) and ``std``, so it is the same on every rerun.
    ``meta["reward_noise"]`` records the std, the source and the seed keys; the
    sweep's true value is the noise-free one (:func:`true_value` reads the source).
    """
    from ..estimator import cell_seed

    source = Path(source)
    out = source.with_name(f"{source.name}-noise{float(std):g}")
    if _is_set(out):
        return out
    ts = TrajectorySet.load(source)
    keys = ["reward-noise", source.name, float(std)]
    noise = np.random.default_rng(cell_seed(*keys)).standard_normal(len(ts.rewards))
    meta = {**ts.meta, "reward_noise": {"std": float(std), "source": str(source), "seed_keys": keys}}
    TrajectorySet(np.asarray(ts.rewards, np.float64) + float(std) * noise, ts.offsets, ts.seeds, dt=ts.dt,
                  meta=meta).save(out, overwrite=True)
    return out


def true_value(env: EnvSpec, ts: TrajectorySet, gamma: float) -> float:
    """The value the errors are measured against: the mean fine-grid return, or the exact value."""
    if env.truth == "exact":
        from ..envs import env_class

        return float(env_class(env.id).true_value_of(gamma=gamma, horizon=env.horizon, **env.env_kwargs))
    source = ts.meta.get("reward_noise", {}).get("source")
    if source is not None:  # observation noise is not part of the value
        ts = TrajectorySet.load(source, verify=False)
    return float(np.mean(quad.full_many(ts, dt=ts.dt, gamma=gamma)))


# -- jobs -----------------------------------------------------------------------------------------

DATA_KEY = b"mcquad.data"  # a part's Parquet metadata: the digest of the data set it was computed on


def data_digest(ts: TrajectorySet) -> str:
    """A short digest of a loaded set's contents (from the checksums its ``meta.json`` records)."""
    return _digest(ts.meta.get("sha256"))


def _part_done(part: Path, item: dict) -> bool:
    """True if ``part`` is this job's finished table (a damaged or foreign file is recomputed).

    A part computed on other data of the same spec (a policy whose weights changed since: the
    collection is cached under another name) is foreign too: each part records the digest of its
    data set (``DATA_KEY``); a part without one (written by an older version) is checked by its
    true value instead."""
    if not part.is_file():
        return False
    try:
        import pyarrow.parquet as pq

        recorded = (pq.read_schema(part).metadata or {}).get(DATA_KEY)
        if recorded is not None and recorded.decode() != item.get("data_digest"):
            return False
        df = pd.read_parquet(part)
    except (OSError, ValueError, TypeError, KeyError):  # truncated, not Parquet, ...
        return False
    param = df["param"].to_numpy() if "param" in df else np.zeros(0)
    value = float(item["value"])
    return (list(df.columns) == RESULT_COLUMNS and len(df) == item["trials"] * len(item["budgets"])
            and bool((df["env"] == item["env"]).all() and (df["method"] == item["method"]).all())
            and bool((df["true_value"] == item["true_value"]).all())
            and bool(np.all((param == value) | (np.isnan(param) & np.isnan(value)))))


def _job(item: dict) -> str:
    part = Path(item["part"])
    if _part_done(part, item):
        return str(part)
    ts = TrajectorySet.load(item["data"], verify=False)  # verified once by the parent
    method = get_method(item["method_name"])
    options = dict(item["options"])
    value = item["value"]
    if method.per_start is not None:
        vals, costs = method.per_start(ts, value, dt=ts.dt, gamma=item["gamma"], **options)
        h_hat = quad.h_hat(ts.lengths, costs)
        mean_points = float(np.mean(costs))
    frames, refs = [], {}
    for k, budget in zip(item["multipliers"], item["budgets"]):
        gens = trial_generators(item["trials"], item["seed"], item["env"], item["method"], value, budget)
        if method.per_start is not None:
            tr = budgeted_trials(vals, costs, budget, gens)
            hh, mp, choice = h_hat, mean_points, [""] * item["trials"]
            levels, own = [((1.0, vals, costs),) if ok else None for ok in tr.feasible], None
        else:
            res = method.trials(ts, value, budget, gens, dt=ts.dt, gamma=item["gamma"], **options)
            tr, hh, mp = res.trials, np.nan, res.mean_points  # ĥ is a per-start notion
            choice = res.choice or [""] * item["trials"]  # what a self-tuning method picked, per trial
            levels = res.levels or [None] * item["trials"]
            own = (res.details["probe"], res.details["uncorrected"]) if "probe" in res.details else None
        iv = _interval(ts, tr, levels, mp, item, value, budget, refs, own)
        T = item["trials"]  # columns of arrays: no Python object per trial and column
        frames.append(pd.DataFrame({
            "budget_multiplier": np.full(T, k), "budget": np.full(T, budget), "trial": np.arange(T),
            "estimate": tr.estimate, "n_trajectories": tr.n_trajectories, "points_used": tr.points_used,
            "h_hat": np.full(T, hh, dtype=np.float64), "mean_points": np.full(T, mp, dtype=np.float64),
            "choice": list(choice), **dict(zip(INTERVAL_COLUMNS, iv))}))
    df = pd.concat(frames, ignore_index=True)
    df.insert(0, "env", item["env"])
    df.insert(1, "env_id", item["env_id"])
    df.insert(2, "method", item["method"])
    df.insert(3, "method_name", item["method_name"])
    df.insert(4, "rule", options.get("rule", "trapezoid"))
    df.insert(5, "accept", options.get("accept", ""))
    df.insert(6, "param_name", method.parameter)
    df.insert(7, "param", float(value))
    df["true_value"] = item["true_value"]
    df["abs_error"] = (df["estimate"] - df["true_value"]).abs()
    df["feasible"] = df["n_trajectories"] > 0
    write_atomic(part, lambda p: _write_part(df[RESULT_COLUMNS], p, item.get("data_digest")))
    return str(part)


INTERVAL_COLUMNS = ["std", "mc_half_width", "bias_estimate", "bias_se", "residual", "quad_term", "half_width",
                    "correction", "covers", "covers_mc", "probe_points", "level_bias"]


def _interval(ts, tr, levels, mean_points, item, value, budget, refs, own=None) -> list[np.ndarray]:
    """The interval columns of one cell's trials (:data:`INTERVAL_COLUMNS`).

    The bias probe draws its starts with generators of its own (keys of the cell and ``"probe"``), so
    the trials' draws, and so their estimates, are those of a sweep without it; its observations are
    reported in ``probe_points``, beside the budget.  ``refs`` memoises the reference level by its
    points.  A method that declares no levels gets the Student-t interval only (``covers`` is then
    ``covers_mc``, the probe columns NaN).  ``own``: ``(probe, uncorrected estimates)`` of a method
    that corrects its estimate by a probe of its own (``corrected``), whose interval is the corrected one.
    """
    T = len(tr.estimate)
    std = tr.std if tr.std is not None else np.full(T, np.nan)
    mc = interval(tr.estimate, std, tr.n_trajectories, kind="mc")
    truth = float(item["true_value"])
    # the bias of what each trial averages, measured on the whole pool (the probe's bias estimate's target)
    level_bias = np.array([np.nan if lv is None else sum(w * float(np.mean(v)) for w, v, _ in lv) - truth
                           for lv in levels])
    if own is not None:  # a bias-corrected method: its own probe, charged to its budget
        pr, raw = own
        tot = interval(raw, std, tr.n_trajectories, probe=pr, correct=True)
        return [std, tot.mc_half_width, pr.bias, pr.bias_se, pr.residual, tot.quad_term, tot.half_width,
                tot.correction, tot.covers(truth), mc.covers(truth), pr.points, level_bias]
    lev = [lv for lv in levels if lv is not None]
    if not lev:
        nan = np.full(T, np.nan)
        return [std, mc.mc_half_width, nan, nan, nan, np.zeros(T), mc.half_width, np.zeros(T),
                mc.covers(truth), mc.covers(truth), nan, level_bias]
    points = max(float(np.sum([w * np.mean(c) for w, _, c in lv])) for lv in lev)
    ref = reference_table_memo(ts, points if np.isfinite(points) else mean_points, refs, gamma=item["gamma"])
    pr = probe(levels, ref, trial_generators(T, item["seed"], item["env"], item["method"], value, budget,
                                             "probe"))
    tot = interval(tr.estimate, std, tr.n_trajectories, probe=pr)
    return [std, tot.mc_half_width, pr.bias, pr.bias_se, pr.residual, tot.quad_term, tot.half_width,
            tot.correction, tot.covers(truth), mc.covers(truth), pr.points, level_bias]


def reference_table_memo(ts, mean_points, memo: dict, *, gamma):
    """:func:`mcquad.estimator.reference_table` of ``ts``, memoised in ``memo`` by its points."""
    from ..estimator import reference_points

    R = reference_points(mean_points, int(ts.lengths.max()))
    if R not in memo:
        memo[R] = reference_table(ts, mean_points, dt=ts.dt, gamma=gamma)
    return memo[R]


def _write_part(df: pd.DataFrame, path: Path, digest: str | None) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    if digest:
        table = table.replace_schema_metadata({**(table.schema.metadata or {}), DATA_KEY: digest.encode()})
    pq.write_table(table, path)


def sweep_jobs(spec: SweepSpec, data: dict[str, Path], truths: dict[str, float], out: Path,
               digests: dict[str, str]) -> list[dict]:
    """The independent jobs of a sweep, one per (env, method, parameter value).

    ``digests``: each env's :func:`data_digest`, recorded in its parts."""
    jobs = []
    for env in spec.envs:
        for m in spec.methods:
            get_method(m.name)  # fail early on an unknown method
            for value in m.values:
                jobs.append(dict(
                    env=env.label, env_id=env.id, data=str(data[env.label]), method=m.label,
                    method_name=m.name, options=m.options, value=value, gamma=spec.gamma,
                    budgets=spec.budgets(env), multipliers=list(spec.budget_multipliers),
                    trials=spec.trials, seed=spec.seed, true_value=truths[env.label],
                    data_digest=digests[env.label],
                    part=str(inside(out, "parts", env.label, m.label, f"{float(value)!r}.parquet"))))
    return jobs


def _read_part(path: str) -> pd.DataFrame:
    try:
        return pd.read_parquet(path)
    except (OSError, ValueError) as e:
        raise DataError(f"cannot read the result part {path!r} ({e}); delete it to recompute it") from None


def _claim(out: Path, run: dict, force: bool) -> None:
    """Make ``out`` the directory of ``run``: resume it, replace a different run of mcquad's, or refuse.

    A different run is replaced only with ``force``, unless it finished no job
    (then nothing is lost); replacing it removes its parts, results, manifest
    and the figures and reports it recorded, and keeps the data cache.  A
    non-empty directory mcquad did not write is refused whatever ``force``.
    """
    refuse_link(out)
    kind = kind_of(out)
    if kind is None and not is_empty_dir(out):
        raise OutputExists(f"output {str(out)!r} is not empty and holds no mcquad run; a sweep writes "
                           "only into a new or empty directory or its own output (choose another --out)")
    if kind not in (None, "sweep"):
        raise OutputExists(f"output {str(out)!r} holds an mcquad {kind}, not a sweep (choose another --out)")
    if kind == "sweep":
        _check_own_files(out)
    stamp = out / "run.json"
    try:
        old = json.loads(stamp.read_text()) if stamp.is_file() else None
    except (OSError, ValueError):
        old = {}
    if old is not None and old != run:
        finished = (out / "results.parquet").exists() or any((out / "parts").rglob("*.parquet"))
        if finished and not force:
            raise OutputExists(f"output {str(out)!r} already holds a different run "
                               "(use --force to replace it)")
        _remove_parts(out / "parts")
        for f in [out / "results.parquet", out / "manifest.json", *recorded(out)]:
            f.unlink(missing_ok=True)
        mark(out, "sweep", keep_files=False)
    mark(out, "sweep")
    record(out, stamp)  # recorded first: a kill between the two leaves no unrecorded file of mcquad's
    write_atomic(stamp, lambda p: p.write_text(json.dumps(run, indent=2)))


_OWN_FILES = ("run.json", "results.parquet", "manifest.json")


def _check_own_files(out: Path) -> None:
    """Refuse to overwrite or delete a run.json, results.parquet or manifest.json in ``out`` that its
    marker does not record as mcquad's (one a user put into mcquad's sweep directory)."""
    if not records_own_files(out):
        return  # an older marker: these files are the run's
    own = {p.name for p in recorded(out)}
    for name in _OWN_FILES:
        if (out / name).exists() and name not in own:
            raise OutputExists(f"{str(out / name)!r} was not written by mcquad (its marker does not record it); "
                               "a sweep neither overwrites nor deletes it (move it away)")


def _remove_parts(parts: Path) -> None:
    """Delete the result parts (``*.parquet``) under ``parts`` and the folders they leave empty; any
    other file (not one a sweep writes) stays, with its folders."""
    if not parts.is_dir() or parts.is_symlink():
        return
    for root, _dirs, files in os.walk(parts, topdown=False):
        for f in files:
            if f.endswith(".parquet") or ".parquet.tmp-" in f:
                os.unlink(os.path.join(root, f))
        with contextlib.suppress(OSError):
            os.rmdir(root)  # only once empty


def run_sweep(spec: SweepSpec, out, *, data_dir=None, engine: str = "joblib", n_jobs: int | None = None,
              address: str | None = None, progress: bool = True, force: bool = False,
              quick: bool = False) -> pd.DataFrame:
    """Run ``spec`` into directory ``out`` (resuming finished jobs) and return the results table."""
    out = check_target(out)
    run = json.loads(json.dumps({"spec": spec.raw, "name": spec.name, "quick": quick}, default=str))
    with made_dirs(out), locked(out):
        _claim(out, run, force)
        t0, rev_at_start = time.perf_counter(), git_revision()  # the code that collects, not only the one that sweeps
        # Collected sets are cached by spec: MCQUAD_DATA_DIR shares them between output directories.
        data_dir = Path(data_dir or os.environ.get("MCQUAD_DATA_DIR") or out / "data")
        data, truths, stats, digests = {}, {}, {}, {}
        for env in spec.envs:
            data[env.label] = env_data(env, data_dir, engine=None if engine == "joblib" else engine,
                                       n_jobs=n_jobs, address=address, progress=progress, force=force)
            ts = TrajectorySet.load(data[env.label])
            truths[env.label] = true_value(env, ts, spec.gamma)
            digests[env.label] = data_digest(ts)
            g = quad.full_many(ts, dt=ts.dt, gamma=spec.gamma)
            stats[env.label] = {"true_value": truths[env.label], "n_starts": len(ts),
                                "return_min": float(g.min()), "return_max": float(g.max()),
                                "return_std": float(g.std(ddof=1)) if len(g) > 1 else 0.0,
                                "length_min": int(ts.lengths.min()), "length_max": int(ts.lengths.max()),
                                "data": str(data[env.label]), "truth": env.truth,
                                "smooth_rewards": env.smooth_rewards, "paper_h_hat": env.paper_h_hat,
                                "paper_true_value": env.paper_true_value}
        t_data = time.perf_counter() - t0
        jobs = sweep_jobs(spec, data, truths, out, digests)
        parts = run_jobs(_job, jobs, engine=engine, n_jobs=n_jobs, address=address, progress=progress,
                         desc=f"sweep {spec.name}")
        df = pd.concat([_read_part(p) for p in parts], ignore_index=True)
        record(out, out / "results.parquet")
        write_atomic(out / "results.parquet", lambda p: df.to_parquet(p, index=False))
        manifest = {"name": spec.name, "title": spec.title, "quick": quick, "spec": spec.raw,
                    "report": spec.report, "paper_tolerances": spec.paper_tolerances, "envs": stats,
                    "versions": package_versions(), "git_revision": git_revision(),
                    "git_revision_at_start": rev_at_start, "engine": engine, "n_jobs": n_jobs,
                    "created_at": _dt.datetime.now(_dt.UTC).isoformat(),
                    "seconds": {"data": t_data, "sweep": time.perf_counter() - t0 - t_data}}
        text = json.dumps(manifest, indent=2, default=str)
        record(out, out / "manifest.json")
        write_atomic(out / "manifest.json", lambda p: p.write_text(text))
    return df
