"""`mcquad reproduce coverage --quick`: the coverage report of the default interval, end to end."""

import pandas as pd

from mcquad.cli import main


def test_quick_coverage_report(tmp_path):
    out = tmp_path / "cov"
    assert main(["reproduce", "coverage", "--quick", "--out", str(out), "--quiet", "--jobs", "1"]) == 0
    df = pd.read_parquet(out / "results.parquet")
    cov = pd.read_csv(out / "coverage.csv")
    for f in ("report.md", "coverage.png", "coverage.pdf"):
        assert (out / f).is_file()
    # the report's numbers are the trials': coverage per cell from the rows' own `covers`
    ok = df[df["feasible"]]
    want = ok.groupby(["env", "method", "param", "budget"])["covers"].mean()
    got = cov.set_index(["env", "method", "param", "budget"])["coverage"]
    pd.testing.assert_series_equal(got.loc[want.index], want, check_names=False)
    # at few points the Student-t interval misses; the default one holds in most cells
    few = cov[cov["mean_points"] <= 9]
    assert len(few) and few["coverage_mc"].mean() < 0.5
    assert (cov["coverage"] >= 0.9).mean() >= 0.8
    held = cov[cov["n_feasible"] > 0]  # (a cell of infeasible trials only has no interval)
    assert len(held) < len(cov) and (held["half_width"] >= held["mc_half_width"]).all()
    # the probe's bias estimate is within 3 standard errors of the bias measured on the pool
    assert cov["bias_within_3se"].mean() >= 0.9
    text = (out / "report.md").read_text()
    assert "## Coverage per method" in text and "oracle width" in text
