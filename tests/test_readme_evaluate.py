"""The README's "Evaluate your own policy" example runs on an env mcquad does not ship."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_evaluate_your_own_policy_example_runs(capsys):
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Evaluate your own policy") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert '"MountainCarContinuous-v0"' in code
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    m = re.search(
        r"value (-?[\d.]+), 95% interval \[(-?[\d.]+), (-?[\d.]+)\]: (\d+) trajectories, (\d+) of 3000", out
    )
    assert m, out
    value, lo, hi, n, used = float(m[1]), float(m[2]), float(m[3]), int(m[4]), int(m[5])
    assert lo <= value <= hi and n > 1 and used <= 3000
