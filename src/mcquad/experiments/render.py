"""Turn a finished sweep directory into figures and ``report.md``.

What is written depends on the run's declared report kind (the spec's ``report``, recorded in
the manifest) and on the declared properties of its methods (:class:`.methods.Method`):
``paper`` methods with the trapezoid rule are the paper's uniform and adaptive baselines,
``adaptive`` ones are plotted at ĥ, ``tuned`` ones have no oracle-best parameter.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .. import plotting
from ..errors import DataError, InvalidArgument, OutputExists
from ..outputs import inside, kind_of, record, recorded
from . import figures, stats, tables
from .methods import get_method
from .spec import REPORTS


@dataclass(frozen=True)
class Roles:
    """The method labels of a run, in run order, grouped by their methods' declared properties."""

    labels: tuple[str, ...]
    adaptive: tuple[str, ...]  # observations depend on the rewards (plotted at ĥ)
    paper: tuple[str, ...]  # the paper's methods, with the trapezoid rule
    paper_uniform: tuple[str, ...]  # ... that observe uniformly
    paper_adaptive: tuple[str, ...]  # ... that observe adaptively
    tuned: tuple[str, ...]  # self-tuning: no oracle-best parameter
    peer: tuple[str, ...]  # other libraries' samplers, for comparison
    budgeted: tuple[str, ...]  # budget-aware: their points include a pilot


def roles(df: pd.DataFrame) -> Roles:
    """The :class:`Roles` of the methods in the results table ``df`` (columns method, method_name, rule)."""
    rows = df.drop_duplicates("method")[["method", "method_name", "rule"]].itertuples(index=False)
    props = [(label, get_method(name), rule == "trapezoid") for label, name, rule in rows]

    def where(test):
        return tuple(label for label, m, trapezoid in props if test(m, trapezoid))

    return Roles(labels=where(lambda m, t: True), adaptive=where(lambda m, t: m.adaptive),
                 paper=where(lambda m, t: m.paper and t),
                 paper_uniform=where(lambda m, t: m.paper and t and not m.adaptive),
                 paper_adaptive=where(lambda m, t: m.paper and t and m.adaptive),
                 tuned=where(lambda m, t: m.tuned), peer=where(lambda m, t: m.peer),
                 budgeted=where(lambda m, t: m.kind == "budgeted"))


def _revisions(manifest: dict) -> str:
    """The git revision of the run; both when the code changed between collection and sweep."""
    end = manifest.get("git_revision")
    start = manifest.get("git_revision_at_start", end)
    return f"{start or 'n/a'} (collection) / {end or 'n/a'} (sweep)" if start != end else (end or "n/a")


def load_run(out) -> tuple[pd.DataFrame, dict]:
    """The results table and manifest of a finished sweep directory."""
    out = Path(out)
    if not (out / "results.parquet").is_file() or not (out / "manifest.json").is_file():
        raise DataError(f"{str(out)!r} holds no finished sweep (results.parquet and manifest.json)")
    try:
        df, manifest = pd.read_parquet(out / "results.parquet"), json.loads((out / "manifest.json").read_text())
    except (OSError, ValueError) as e:
        raise DataError(f"cannot read the sweep in {str(out)!r}: {e}") from None
    _check_manifest(manifest, out / "manifest.json")
    missing = [c for c in MINIMAL_COLUMNS if c not in df.columns]
    if missing:
        raise DataError(f"{str(out / 'results.parquet')!r} lacks the columns {', '.join(missing)}")
    return df, manifest


# what a report reads of a run: the manifest's keys with their types, the results' columns
MANIFEST_KEYS = {"name": str, "envs": dict, "versions": dict, "seconds": dict}
MINIMAL_COLUMNS = ("env", "method", "method_name", "param", "budget", "estimate", "true_value", "abs_error",
                   "feasible")


def _check_manifest(manifest, path: Path) -> None:
    """Refuse a manifest that lacks a key a report reads, holds one of the wrong type, or whose ``name``
    (a figure's file name) or ``report`` could not be mcquad's: a hand-edited manifest is one line, never
    a traceback or a figure written outside the output."""
    if not isinstance(manifest, dict):
        raise DataError(f"{str(path)!r} is not a JSON object")
    for key, kind in MANIFEST_KEYS.items():
        if not isinstance(manifest.get(key), kind):
            raise DataError(f"{str(path)!r}: {key!r} is missing or not a {kind.__name__} "
                            f"(got {manifest.get(key)!r:.60})")
    try:
        inside(path.parent, manifest["name"])
    except InvalidArgument as e:
        raise DataError(f"{str(path)!r}: 'name': {e}") from None
    if "/" in manifest["name"] or manifest.get("report", "sweep") not in REPORTS:
        raise DataError(f"{str(path)!r}: 'name' {manifest['name']!r} or 'report' {manifest.get('report')!r} "
                        "is not one mcquad writes")
    if not all(isinstance(manifest["seconds"].get(k), (int, float)) for k in ("data", "sweep")):
        raise DataError(f"{str(path)!r}: 'seconds' needs numbers 'data' and 'sweep'")


def _written(out: Path, figure_paths) -> dict:
    return {"figure": [str(p) for p in figure_paths], "report": str(out / "report.md"),
            "summary": str(out / "summary.csv")}


def _and(names) -> str:
    names = list(names)
    return ", ".join(names[:-1]) + f" and {names[-1]}" if len(names) > 1 else "".join(names)


def render(out, *, n_boot: int = 2000) -> dict:
    """Write the figure (PNG + PDF) and ``report.md`` for the sweep in ``out``; returns the paths.

    The files are recorded in the output's marker, so a run that replaces this
    one (``--force``) removes them too.
    """
    names = _check_own(Path(out))
    absent = [Path(out) / n for n in names if not (Path(out) / n).exists()]
    try:
        paths = _render(Path(out), n_boot)
    except BaseException as e:  # what this call wrote is not left behind, unrecorded, to block the next plot
        for p in absent:
            p.unlink(missing_ok=True)
        if isinstance(e, KeyError):  # a key inside the manifest's tables, or a column, not checked above
            raise DataError(f"the sweep in {str(out)!r} lacks {e} in its manifest.json or results.parquet "
                            "(hand-edited, or written by another mcquad)") from None
        raise
    record(out, *paths["figure"], paths["report"], paths["summary"], *paths.get("tables", []))
    return paths


def _check_own(out: Path) -> list[str]:
    """Refuse to write into ``out`` unless mcquad's marker says it is a sweep, and to overwrite a file there
    that mcquad did not record as its own (a ``report.md`` of the user's, say); returns the names plot writes."""
    if kind_of(out) != "sweep":
        raise OutputExists(f"{str(out)!r} is not a sweep output of mcquad's (no .mcquad marker saying so); "
                           "plot writes figures and report.md only into one")
    _, manifest = load_run(out)
    kind = manifest.get("report", "sweep")
    stem = "compare" if kind == "compare" else manifest.get("name") if kind == "sweep" else kind
    own = {p.name for p in recorded(out)}
    names = ["report.md", "summary.csv", "compare.csv", "coverage.csv", f"{stem}.png", f"{stem}.pdf"]
    for name in names:
        if (out / name).exists() and name not in own:
            raise OutputExists(f"{str(out / name)!r} was not written by mcquad; plot does not overwrite it "
                               "(move it away)")
    return names


def _render(out: Path, n_boot: int) -> dict:
    df, manifest = load_run(out)
    summary = stats.summarise(df, n_boot=n_boot)
    summary.to_csv(out / "summary.csv", index=False)
    kind = manifest.get("report", "sweep")
    if kind == "compare":
        return render_compare(out, df, manifest, summary)
    if kind == "coverage":
        return render_coverage(out, df, manifest)
    envs, name, r = list(manifest["envs"]), manifest["name"], roles(df)
    stem = name if kind == "sweep" else kind
    make = figures.figure2 if kind == "figure2" else figures.figure1
    paths = plotting.save(make(summary, envs, adaptive=r.adaptive), out, stem)
    n_inf = int((~df["feasible"]).sum())
    md = [f"# {manifest.get('title') or name}", "",
          f"Sweep `{name}`{' (quick)' if manifest.get('quick') else ''}: {len(df):,} trials, "
          f"{n_inf:,} infeasible (no trajectory affordable within the budget; counted, not averaged). "
          f"mcquad {manifest['versions'].get('mcquad')}, git {_revisions(manifest)}, "
          f"data {manifest['seconds']['data']:.1f} s, sweep {manifest['seconds']['sweep']:.1f} s.", "",
          f"![{stem}]({stem}.png)", "", "## Environments", "",
          "Returns are in fine steps (dt = 1 per fine step) unless the env says otherwise.", "",
          tables.env_table(manifest["envs"]), ""]
    for env in envs:
        facts = manifest["envs"][env]
        md += [f"## {env}", "", "### Best parameter of each method, per budget", "",
               tables.winners_table(summary, env), ""]
        if kind == "figure1":
            claim = stats.figure1_claim(summary, env, uniform=r.paper_uniform, adaptive=r.paper_adaptive)
            md += [f"Paper's Figure-1 claim at the smallest budget: {tables.figure1_claim_text(*claim)}.", ""]
        if kind == "figure2":
            t = stats.large_h(summary, env, uniform=r.paper_uniform, adaptive=r.paper_adaptive)
            md += ["### ĥ(ε), ours and the paper's", "",
                   tables.h_hat_table(summary, env, adaptive=r.paper_adaptive,
                                      tolerances=manifest.get("paper_tolerances") or (),
                                      paper=facts.get("paper_h_hat")), "",
                   "### Large h: mean log10 error over the cells from h = 500 fine steps to the largest "
                   "uniform h", "", tables.large_h_table(t), ""]
            if facts.get("paper_true_value"):
                md += [f"True value: ours {tables.fmt(facts['true_value'])}, "
                       f"paper's policy {facts['paper_true_value']:,}.", ""]
        md += ["### Mean absolute error [95% bootstrap interval] over trials", "",
               tables.cell_table(summary, env), ""]
    (out / "report.md").write_text("\n".join(md))
    return _written(out, paths)


def render_compare(out: Path, df: pd.DataFrame, manifest: dict, summary: pd.DataFrame) -> dict:
    """``compare.png``/``.pdf`` and ``report.md`` for a compare sweep: best-vs-best tables and the targets."""
    envs, r = list(manifest["envs"]), roles(df)
    rows = stats.compare_rows(summary, uniform=r.paper_uniform, adaptive=r.paper_adaptive, tuned=r.tuned)
    rows.to_csv(out / "compare.csv", index=False)
    paths = plotting.save(figures.compare_figure(rows, envs, paper=r.paper, tuned=r.tuned), out, "compare")
    n_inf = int((~df["feasible"]).sum())
    tuned = _and(f"`{m}`" for m in r.tuned)
    md = [f"# {manifest.get('title') or manifest['name']}", "",
          f"Sweep `{manifest['name']}`{' (quick)' if manifest.get('quick') else ''}: {len(df):,} trials, "
          f"{n_inf:,} infeasible (counted, not averaged). mcquad {manifest['versions'].get('mcquad')}, "
          f"git {_revisions(manifest)}, data {manifest['seconds']['data']:.1f} s, "
          f"sweep {manifest['seconds']['sweep']:.1f} s.", "",
          "Each method at its **oracle-best parameter** per budget (the parameter with the smallest mean "
          "absolute error over the trials, chosen knowing the true value)"
          + (f"; {tuned} {'has' if len(r.tuned) == 1 else 'have'} no such choice: "
             "it tunes itself from a pilot charged to the budget and never sees the true value"
             if r.tuned else "")
          + ". Cells: mean |V̂ − v| [95% bootstrap interval] ×ratio to the best uniform trapezoid (parameter, "
          "points per trajectory" + (f": for {_and(r.budgeted)} every point charged, pilots included, per "
                                     "trajectory used" if r.budgeted else "")
          + "). Paper methods: " + ", ".join(r.paper) + ".", "",
          *([f"Left out (policy not shipped): {', '.join(manifest['spec']['envs_left_out'])}.", ""]
            if manifest["spec"].get("envs_left_out") else []),
          "![compare](compare.png)", "", "## Environments", "",
          "Time is in fine steps (dt = 1) for CartPole and in seconds for LinearQuadratic (its set's dt); "
          "`exact` truth is the closed-form value, so the error includes the fine grid's own bias and the "
          "finite pool of start states.", "", tables.env_table(manifest["envs"]), ""]
    for env in envs:
        smooth = manifest["envs"][env].get("smooth_rewards", False)  # the 0.5x target is for smooth rewards
        md += [f"## {env}", "", "### Targets", "",
               *tables.compare_targets(rows, env, smooth=smooth, paper=r.paper + r.peer, tuned=r.tuned), "",
               "### Best parameter of each method", "", tables.compare_table(rows, env), ""]
        for m in r.tuned:
            md += [f"### What {m} chose", "", tables.choices_table(df, env, m), ""]
    md += ["## Every cell", ""]
    for env in envs:
        md += [f"### {env}", "", tables.cell_table(summary, env), ""]
    (out / "report.md").write_text("\n".join(md))
    return {**_written(out, paths), "tables": [str(out / "compare.csv")]}


def render_coverage(out: Path, df: pd.DataFrame, manifest: dict) -> dict:
    """``coverage.png``/``.pdf``, ``coverage.csv`` and ``report.md`` for a coverage sweep: how often each
    method's default interval holds the true value, and its width against the oracle width."""
    r = roles(df)
    cov = stats.coverage(df, tuned=r.tuned)
    cov.to_csv(out / "coverage.csv", index=False)
    by = stats.coverage_by_method(cov)
    envs = list(manifest["envs"])
    paths = plotting.save(figures.coverage_figure(cov, envs), out, "coverage")
    c = cov[cov["n_feasible"] > 0]
    below = c[c["coverage"] < 0.9]
    level = manifest.get("confidence", 0.95)
    md = [f"# {manifest.get('title') or manifest['name']}", "",
          f"Sweep `{manifest['name']}`{' (quick)' if manifest.get('quick') else ''}: {len(df):,} trials in "
          f"{len(c):,} cells (env, method, parameter, budget), {int((~df['feasible']).sum()):,} infeasible "
          f"trials (counted, not averaged). mcquad {manifest['versions'].get('mcquad')}, git "
          f"{_revisions(manifest)}, data {manifest['seconds']['data']:.1f} s, sweep "
          f"{manifest['seconds']['sweep']:.1f} s.", "",
          f"Coverage: the fraction of a cell's feasible trials whose interval holds the true value; nominal "
          f"{level:.0%}. The default interval (`total`) holds the Monte-Carlo and the quadrature error "
          "(docs/DESIGN.md, \"Intervals\"); the Student-t interval of the Monte-Carlo error alone (`mc`) is "
          "shown for contrast.", "",
          f"**{len(c) - len(below):,} of {len(c):,} cells** have the default interval's coverage at least 90%; "
          f"the Student-t interval's: {int((c['coverage_mc'] >= 0.9).sum()):,}. Bias estimates within 3 "
          f"standard errors of the measured bias: {c['bias_within_3se'].mean():.1%} of the trials (mean over "
          "cells). Worst cell: "
          + (f"{c['coverage'].min():.0%} ({_cell_name(c.loc[c['coverage'].idxmin()])})." if len(c) else "none."),
          "", "![coverage](coverage.png)", "", "## Environments", "", tables.env_table(manifest["envs"]), ""]
    if r.tuned:
        md += ["## Width against the oracle width", "",
               "Mean half-width of the default interval over the *oracle width*: the Monte-Carlo "
               "half-width of the oracle-best cell at that budget (the method and parameter with the "
               f"smallest mean absolute error, chosen knowing the true value; {_and(r.tuned)} excluded).",
               "", tables.width_table(cov, r.tuned), "",
               f"### {_and(r.tuned)}'s bias estimate", "",
               "The fraction of trials whose bias estimate (the probe's, `bias_estimate`) lies within 3 of "
               "its standard errors of the bias of what the trial averages, measured on the whole pool "
               "(`level_bias`).", "", tables.bias_table(cov, r.tuned), ""]
    md += ["## Coverage per method", "",
           "Each cell: the worst coverage of the default interval over the method's parameters (`*`: "
           "below 90%), in brackets the Student-t interval's worst.", ""]
    for env in envs:
        md += [f"### {env}", "", tables.coverage_table(by, env), ""]
    if len(below):
        md += ["## Cells below 90%", "", "| env | method | param | B | points/traj | coverage | Student t | "
               "half-width / oracle |", "|---|---|---|---|---|---|---|---|"]
        for row in below.itertuples():
            md.append(f"| {row.env} | {row.method} | {tables.param_text(row.param)} | {row.budget:,} | "
                      f"{tables.fmt(row.mean_points)} | {row.coverage:.0%} | {row.coverage_mc:.0%} | "
                      f"{tables.fmt(row.width_ratio)} |")
        md.append("")
    (out / "report.md").write_text("\n".join(md))
    return {**_written(out, paths), "tables": [str(out / "coverage.csv")]}


def _cell_name(row) -> str:
    return f"{row['env']}, {row['method']} {tables.param_text(row['param'])}, B = {row['budget']:,}"
