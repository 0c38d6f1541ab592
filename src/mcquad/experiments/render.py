"""Turn a finished sweep directory into figures and ``report.md``."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from .. import plotting
from ..errors import DataError
from ..outputs import record
from . import report

# The paper's printed ĥ(ε) (REFERENCE.md), fine steps, at ε = 0.125 / 1 / 16 / 256 / 4096.
PAPER_H_HAT = {
    "Hopper": (40, 110, 435, 2084, 7774),
    "Swimmer": (52, 148, 606, 2331, 19923),
    "Ant": (25, 72, 285, 1196, 5157),
    "HalfCheetah": (15, 42, 169, 678, 2725),
    "InvertedDoublePendulum": (241, 948, 7042, 24833, 25000),
}
PAPER_TOLS = (0.125, 1.0, 16.0, 256.0, 4096.0)
PAPER_TRUE_VALUE = {"Swimmer": 14139, "Hopper": 59060, "Ant": 124009, "HalfCheetah": 269098}


def _revisions(manifest: dict) -> str:
    """The git revision of the run; both when the code changed between collection and sweep."""
    end, start = manifest.get("git_revision"), manifest.get("git_revision_at_start", manifest.get("git_revision"))
    return f"{start or 'n/a'} (collection) / {end or 'n/a'} (sweep)" if start != end else (end or "n/a")


def load_run(out) -> tuple[pd.DataFrame, dict]:
    """The results table and manifest of a finished sweep directory."""
    out = Path(out)
    if not (out / "results.parquet").is_file() or not (out / "manifest.json").is_file():
        raise DataError(f"{str(out)!r} holds no finished sweep (results.parquet and manifest.json)")
    try:
        return pd.read_parquet(out / "results.parquet"), json.loads((out / "manifest.json").read_text())
    except (OSError, ValueError) as e:
        raise DataError(f"cannot read the sweep in {str(out)!r}: {e}") from None


def _env_section(manifest: dict) -> str:
    lines = ["| env | starts | true value v | return range | return std | length range | truth |",
             "|---|---|---|---|---|---|---|"]
    for env, s in manifest["envs"].items():
        lines.append(f"| {env} | {s['n_starts']} | {report.fmt(s['true_value'])} | "
                     f"{report.fmt(s['return_min'])} … {report.fmt(s['return_max'])} | {report.fmt(s['return_std'])} | "
                     f"{s['length_min']:,} … {s['length_max']:,} | {s['truth']} |")
    return "\n".join(lines)


def h_hat_table(summary: pd.DataFrame, env: str) -> str:
    """Our ĥ(ε) next to the paper's, at the paper's printed tolerances."""
    s = summary[(summary["env"] == env) & summary["method"].str.startswith("adaptive")]
    ours = s.groupby("param")["h_hat"].first()
    paper = PAPER_H_HAT.get(env.split("-")[0])
    lines = ["| ε | ĥ(ε) ours | ĥ(ε) paper |", "|---|---|---|"]
    for k, tol in enumerate(PAPER_TOLS):
        o = ours.get(tol)
        lines.append(f"| {tol:g} | {report.fmt(o) if o is not None else '–'} | {paper[k] if paper else '–'} |")
    return "\n".join(lines)


def render(out, *, n_boot: int = 2000) -> dict:
    """Write the figure (PNG + PDF) and ``report.md`` for the sweep in ``out``; returns the paths.

    The files are recorded in the output's marker, so a run that replaces this
    one (``--force``) removes them too.
    """
    paths = _render(Path(out), n_boot)
    record(out, *paths["figure"], paths["report"], paths["summary"], *paths.get("tables", []))
    return paths


def _render(out: Path, n_boot: int) -> dict:
    df, manifest = load_run(out)
    summary = report.summarise(df, n_boot=n_boot)
    summary.to_csv(out / "summary.csv", index=False)
    envs = list(manifest["envs"])
    name = manifest["name"]
    if name.startswith("compare"):
        return render_compare(out, df, manifest, summary)
    stem = "figure2" if name.startswith("figure2") else "figure1" if name.startswith("figure1") else name
    fig = plotting.figure2(summary, envs) if stem == "figure2" else plotting.figure1(summary, envs)
    paths = plotting.save(fig, out, stem)
    n_inf = int((~df["feasible"]).sum())
    md = [f"# {manifest.get('title') or name}", "",
          f"Sweep `{name}`{' (quick)' if manifest.get('quick') else ''}: {len(df):,} trials, "
          f"{n_inf:,} infeasible (no trajectory affordable within the budget; counted, not averaged). "
          f"mcquad {manifest['versions'].get('mcquad')}, git {_revisions(manifest)}, "
          f"data {manifest['seconds']['data']:.1f} s, sweep {manifest['seconds']['sweep']:.1f} s.", "",
          f"![{stem}]({stem}.png)", "", "## Environments", "",
          "Returns are in fine steps (dt = 1 per fine step) unless the env says otherwise.", "",
          _env_section(manifest), ""]
    for env in envs:
        md += [f"## {env}", "", "### Best parameter of each method, per budget", "",
               report.winners_table(summary, env), ""]
        if stem == "figure1":
            ok, text = report.paper_claim_figure1(summary, env)
            md += [f"Paper's Figure-1 claim at the smallest budget: {text}.", ""]
        if stem == "figure2":
            md += ["### ĥ(ε), ours and the paper's", "", h_hat_table(summary, env), "",
                   "### Large h: mean log10 error over the cells from h = 500 fine steps to the largest uniform h", "",
                   report.large_h_table(summary, env), ""]
            pv = PAPER_TRUE_VALUE.get(env.split("-")[0])
            if pv:
                md += [f"True value: ours {report.fmt(manifest['envs'][env]['true_value'])}, paper's policy {pv:,}.", ""]
        md += ["### Mean absolute error [95% bootstrap interval] over trials", "",
               report.cell_table(summary, env), ""]
    (out / "report.md").write_text("\n".join(md))
    return {"figure": [str(p) for p in paths], "report": str(out / "report.md"), "summary": str(out / "summary.csv")}


# -- the compare sweep (issue 5) -------------------------------------------------------------------

def compare_figure(rows: pd.DataFrame, envs: list[str]):
    """Per env: each method's error at its oracle-best parameter against the budget (log-log)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(envs), figsize=(5.2 * len(envs), 4.2), squeeze=False)
    for ax, env in zip(axes[0], envs):
        r = rows[rows["env"] == env]
        for i, m in enumerate(sorted(set(rows["method"]))):  # same colour for a method in every panel
            g = r[r["method"] == m].sort_values("budget")
            ls = "-" if m in report.PAPER_METHODS else "-." if m in report.SELF_TUNED else "--"
            ax.plot(g["budget"], g["mean_abs_error"], ls, marker=".", lw=2.2 if m == "auto" else 1.2, label=m,
                    color=plt.get_cmap("tab20")(i % 20))
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("budget B (observations)")
        ax.set_ylabel("mean |V̂ − v| at the best parameter")
        ax.set_title(env)
    axes[0, 0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig


def render_compare(out: Path, df: pd.DataFrame, manifest: dict, summary: pd.DataFrame) -> dict:
    """``compare.png``/``.pdf`` and ``report.md`` for a compare sweep: best-vs-best tables and the targets."""
    envs = list(manifest["envs"])
    rows = report.compare_rows(summary)
    rows.to_csv(out / "compare.csv", index=False)
    paths = plotting.save(compare_figure(rows, envs), out, "compare")
    n_inf = int((~df["feasible"]).sum())
    md = [f"# {manifest.get('title') or manifest['name']}", "",
          f"Sweep `{manifest['name']}`{' (quick)' if manifest.get('quick') else ''}: {len(df):,} trials, "
          f"{n_inf:,} infeasible (counted, not averaged). mcquad {manifest['versions'].get('mcquad')}, "
          f"git {_revisions(manifest)}, data {manifest['seconds']['data']:.1f} s, "
          f"sweep {manifest['seconds']['sweep']:.1f} s.", "",
          "Each method at its **oracle-best parameter** per budget (the parameter with the smallest mean "
          "absolute error over the trials, chosen knowing the true value); `auto` has no such choice: it tunes "
          "itself from a pilot charged to the budget and never sees the true value. Cells: mean |V̂ − v| "
          "[95% bootstrap interval] ×ratio to the best uniform trapezoid (parameter, points per trajectory: "
          "for shared, mlmc and auto every point charged, pilots included, per trajectory used). "
          "Paper methods: " + ", ".join(report.PAPER_METHODS) + ".", "",
          *([f"Left out (policy not shipped): {', '.join(manifest['spec']['envs_left_out'])}.", ""]
            if manifest["spec"].get("envs_left_out") else []),
          "![compare](compare.png)", "", "## Environments", "",
          "Time is in fine steps (dt = 1) for CartPole and in seconds for LinearQuadratic (its set's dt); "
          "`exact` truth is the closed-form value, so the error includes the fine grid's own bias and the "
          "finite pool of start states.", "", _env_section(manifest), ""]
    for env in envs:
        # the 0.5x target is for smooth rewards: CartPole's smooth reward and smoothed MuJoCo
        smooth = env.endswith("-smooth")
        md += [f"## {env}", "", "### Targets", "", *report.compare_targets(rows, env, smooth=smooth), "",
               "### Best parameter of each method", "", report.compare_table(rows, env), "",
               "### What auto chose", "", report.auto_choices(df, env), ""]
    md += ["## Every cell", ""]
    for env in envs:
        md += [f"### {env}", "", report.cell_table(summary, env), ""]
    (out / "report.md").write_text("\n".join(md))
    return {"figure": [str(p) for p in paths], "report": str(out / "report.md"), "summary": str(out / "summary.csv"),
            "tables": [str(out / "compare.csv")]}
