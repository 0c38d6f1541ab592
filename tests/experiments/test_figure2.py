"""Figure 2 end to end on tiny horizons: collect MuJoCo data with DAU policies, smooth, sweep, plot,
report."""

import json

import pandas as pd
import pytest

from mcquad import policies
from mcquad.cli import main
from mcquad.experiments.spec import load_spec

pytest.importorskip("mujoco")

DAU = [f"dau/{e.label}" for e in load_spec("figure2").envs]


def test_spec_has_the_paper_grids():
    spec = load_spec("figure2")
    hs, tols = (m.values for m in spec.methods)
    assert len(hs) == 41 and hs[0] == 2 and hs[-1] == 3444
    assert len(tols) == 31 and tols[0] == 0.125 and tols[-1] == 4096
    assert {e.label: e.budget_base for e in spec.envs} == {
        "InvertedDoublePendulum": 25000, "Swimmer": 20000, "Hopper": 8000, "HalfCheetah": 25000, "Ant": 25000,
        "Pusher": 25000}
    assert {e.label: e.smoothing_degree for e in spec.envs} == {
        "InvertedDoublePendulum": None, "Swimmer": 7, "Hopper": 7, "HalfCheetah": 5, "Ant": 5, "Pusher": None}
    assert spec.trials == 10 and all(e.n_starts == 1000 for e in spec.envs)


@pytest.mark.skipif(not set(DAU) <= set(policies.available()),
                    reason=f"needs the shipped DAU policies {DAU}")
def test_reproduce_figure2_quick(tmp_path):
    out = tmp_path / "fig2"
    assert main(["reproduce", "figure2", "--quick", "--out", str(out), "--quiet"]) == 0
    for f in ("results.parquet", "figure2.png", "figure2.pdf", "report.md", "manifest.json"):
        assert (out / f).is_file()
    df = pd.read_parquet(out / "results.parquet")
    assert set(df["env"]) == {"InvertedDoublePendulum", "Swimmer", "Hopper", "HalfCheetah", "Ant", "Pusher"}
    manifest = json.loads((out / "manifest.json").read_text())
    envs = manifest["envs"]
    assert "smooth5" in envs["Ant"]["data"] and "smooth" not in envs["InvertedDoublePendulum"]["data"]
    report = (out / "report.md").read_text()
    assert report.count("ĥ(ε) paper") == 6


def test_small_mujoco_sweep_with_smoothing(tmp_path):
    spec = tmp_path / "mini.toml"
    spec.write_text("""
name = "figure2-mini"
trials = 3
budget_multipliers = [1, 4]
[[env]]
id = "mcquad/InvertedDoublePendulum-v0"
label = "IDP"
policy = "dau/InvertedDoublePendulum"
n_starts = 4
horizon = 600
budget_base = 2000
[[env]]
id = "mcquad/InvertedDoublePendulum-v0"
label = "IDP-smooth"
policy = "dau/InvertedDoublePendulum"
n_starts = 4
horizon = 600
budget_base = 2000
smoothing_degree = 7
[[method]]
name = "uniform"
values = [2, 16, 128]
[[method]]
name = "adaptive"
label = "adaptive"
values = [0.125, 1, 16]
""")
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--engine", "serial"]) == 0
    df = pd.read_parquet(out / "results.parquet")
    assert len(df) == 2 * 6 * 2 * 3 and (df["points_used"] <= df["budget"]).all()
    report = (out / "report.md").read_text()
    assert "## IDP-smooth" in report
    smooth = json.loads((out / "manifest.json").read_text())["envs"]["IDP-smooth"]
    assert smooth["data"].endswith("-smooth7")


def test_large_h_compares_only_cells_at_large_steps():
    from mcquad.experiments.stats import large_h

    rows = [  # env, method, param_name, param, budget, h_hat, mean log10 error, infeasible
        ("E", "uniform", "h", 100, 10, 100, 0.0, 0), ("E", "uniform", "h", 600, 10, 600, 2.0, 0),
        ("E", "uniform", "h", 1000, 10, 1000, 3.0, 0), ("E", "adaptive", "tol", 1.0, 10, 200, 9.0, 0),
        ("E", "adaptive", "tol", 8.0, 10, 700, 1.0, 0), ("E", "adaptive", "tol", 64.0, 10, 900, 9.0, 1),
        ("E", "uniform", "h", 600, 20, 600, 1.0, 0), ("E", "adaptive", "tol", 8.0, 20, 800, 1.5, 0),
        ("E", "adaptive", "tol", 512.0, 10, 5000, 9.0, 0),  # beyond the largest uniform h: not compared
        ("F", "adaptive", "tol", 8.0, 10, 800, -5.0, 0),
    ]
    s = pd.DataFrame(rows, columns=["env", "method", "param_name", "param", "budget", "h_hat",
                                    "mean_log10_error", "n_infeasible"])
    t = large_h(s, "E", uniform=["uniform"], adaptive=["adaptive"], h_min=500).set_index("budget")
    # h=100, ĥ=200, ĥ=5000 and infeasible left out
    assert t.loc[10, "uniform"] == 2.5 and t.loc[10, "adaptive"] == 1.0
    assert (t.loc[10, "n_uniform"], t.loc[10, "n_adaptive"]) == (2, 1)
    assert list(t["adaptive_lower"]) == [True, False]
