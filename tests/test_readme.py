"""The README's promises: its Python example runs and says what it claims, its commands are the
ones CI runs, it stays a short front door, and the Guarantees page names tests that exist."""

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_python_example_runs_and_its_comments_hold(capsys):
    code = re.search(r"```python\n(.*?)```", README, re.S).group(1)
    assert len(code.strip().splitlines()) <= 8
    ns = {}
    exec(compile(code, "README.md", "exec"), ns)
    ts, v, values, cost, trials = (ns[k] for k in ("ts", "v", "values", "cost", "trials"))
    # "true value: mean full fine-grid return", against numpy's trapezoid (dt = 1 fine step)
    assert np.isclose(v, np.mean([np.trapezoid(np.asarray(r, np.float64)) for r in ts]), rtol=1e-12)
    # "each return from ~90 of its ~5,300 samples"
    assert 5_200 <= ts.lengths.mean() <= 5_400 and 70 <= cost.mean() <= 110
    # every trial affords trajectories at B = 1000, and the estimate is close to v
    assert np.isfinite(trials.estimate).all() and (trials.n_trajectories >= 1000 // cost.max()).all()
    err = np.nanmean(abs(trials.estimate - v))
    assert 0 < err < 0.01 * abs(v)
    printed = capsys.readouterr().out
    assert printed == (f"v = {v:.1f}, mean |error| = {err:.2f}, points/trajectory = {cost.mean():.0f}\n")


def test_ci_runs_the_readme_test_command():
    # the whole line, install included: CI runs it verbatim in a fresh venv
    test_cmd = re.search(r"^(pip install [^\n]*&& python -m pytest[^\n]*)", README, re.M).group(1).strip()
    ci = (ROOT / ".ci" / "run").read_text()
    assert re.search(rf"^\s*{re.escape(test_cmd)}$", ci, re.M), test_cmd


def test_all_is_what_a_user_wants_and_test_docs_lint_are_their_own():
    import tomllib

    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]

    def resolve(name):  # the requirements of an extra, its mcquad[...] references followed
        out = []
        for req in extras[name]:
            m = re.fullmatch(r"mcquad\[([\w,-]+)\]", req)
            out += [r for n in m[1].split(",") for r in resolve(n)] if m else [req]
        return out

    everything = " ".join(resolve("all"))
    for tool in ("pytest", "hypothesis", "ruff", "mypy", "mkdocs", "torch", "stable-baselines3"):
        assert tool not in everything, tool
    assert any(r.startswith("pytest") for r in resolve("test"))
    assert any(r.startswith("mkdocs") for r in resolve("docs")) and any(r.startswith("ruff") for r in resolve("lint"))


def test_readme_is_a_front_door():
    assert len(README.splitlines()) <= 150
    for link in re.findall(r"\]\(((?:docs|benchmarks)/[^)#]+)", README):  # its links into the site exist
        assert (ROOT / link).exists(), link


def test_guarantees_name_tests_that_exist():
    section = (ROOT / "docs" / "guarantees.md").read_text().split("## Promises", 1)[1]
    named = re.findall(r"`(test_\w+\.py)::(test_\w+)`", section)
    assert len(named) >= 20
    for name, test in named:
        files = list((ROOT / "tests").rglob(name))  # test files may live in subdirectories
        assert files and any(re.search(rf"^def {test}\(", f.read_text(), re.M) for f in files), \
            f"{name}::{test} does not exist"
