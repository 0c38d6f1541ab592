"""The README's "Evaluate your own policy" example runs, and mcquad, a plain loop and SB3 agree."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_evaluate_your_own_policy_example_agrees_with_a_loop_and_sb3(capsys):
    pytest.importorskip("stable_baselines3")
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Evaluate your own policy") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    m = re.search(r"mcquad (-?[\d.]+), 95% interval \[(-?[\d.]+), (-?[\d.]+)\], (\d+) of 2000 rewards observed\n"
                  r"plain loop (-?[\d.]+), SB3 (-?[\d.]+): every reward of the same (\d+) trajectories", out)
    assert m, out
    value, lo, hi, used = float(m[1]), float(m[2]), float(m[3]), int(m[4])
    plain, sb3, n = float(m[5]), float(m[6]), int(m[7])
    assert plain == sb3 and lo <= plain <= hi and used <= 2000 and n > 10
    assert abs(value - plain) < 0.02 * abs(plain)  # the quadrature's bias is small here
    # the figures the README quotes are the ones it prints
    assert f"It prints `{out.splitlines()[0]}` and\n`{out.splitlines()[1]}`" in text
