"""The README's "Evaluate your own policy" example runs, and its number is the plain Gymnasium loop's.

The reference is :func:`mcquad.testing.reference.plain_returns` over the seeds mcquad simulated,
computed here, not the README's own loop: so a wrong mcquad value fails whatever the README prints.
"""

import re
from pathlib import Path

import numpy as np
import pytest

from mcquad.testing.reference import plain_returns

ROOT = Path(__file__).resolve().parents[1]

# mcquad observes a tenth of the rewards, so its value differs from the plain loop's mean over the
# same trajectories by its quadrature error alone: 0.6% in the README's run. A value in the other
# convention (the time integral: 0.05x), with the discount per second, or over other starts (the
# returns' spread over 102 starts is about 2.5% of the mean) misses by more than this.
TOLERANCE = 0.01  # relative to the plain loop's mean


def test_evaluate_your_own_policy_example_equals_a_plain_loop(capsys):
    pytest.importorskip("stable_baselines3")
    import gymnasium

    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Evaluate your own policy") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    out = capsys.readouterr().out
    m = re.search(r"mcquad (-?[\d.]+), 95% interval \[(-?[\d.]+), (-?[\d.]+)\], (\d+) of 2000 rewards observed\n"
                  r"plain loop (-?[\d.]+), SB3 (-?[\d.]+): every reward of the same (\d+) trajectories", out)
    assert m, out
    res, model = scope["res"], scope["model"]
    assert float(m[1]) == round(res.value, 1) and res.points_used == int(m[4]) <= 2000

    seeds = [int(s) for s in res.seeds]
    assert len(set(seeds)) == len(seeds) == int(m[7]) > 10 and min(seeds) >= 0  # reset(seed=0 + m)
    plain, steps = plain_returns(gymnasium.make("Pendulum-v1"), lambda o: model.predict(o, deterministic=True)[0],
                                 seeds)
    assert steps == 200 * len(seeds)
    want = float(np.mean(plain))
    assert float(m[5]) == float(m[6]) == round(want, 1)  # the README's loop and SB3 print the reference
    assert abs(res.value - want) <= TOLERANCE * abs(want), (res.value, want)
    # the figures the README quotes are the ones it prints
    assert f"It prints `{out.splitlines()[0]}` and\n`{out.splitlines()[1]}`" in text
