"""Small sweep spec files on CartPole, as TOML text, for tests and examples.

    >>> text = cartpole_sweep("tiny", trials=3, n_starts=4, budget_base=300, refine=2,
    ...                       methods=[{"name": "uniform", "values": [1, 4]}])

The text is laid out one key per line, in the order given, so that a test can edit it
with plain string replacement (``"trials = 3"`` -> ``"trails = 3"``).
"""

from __future__ import annotations


def _value(v) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + " }"
    return repr(v)


def _lines(table: dict) -> list[str]:
    return [f"{k} = {_value(v)}" for k, v in table.items()]


def cartpole_sweep(name: str, *, trials: int, n_starts: int, budget_base: int, refine: int,
                   methods: list[dict], seed: int | None = None, budget_multipliers=(1, 2),
                   policy: str = "cartpole/drop") -> str:
    """A sweep spec: one ``mcquad/CartPole-v0`` env (label CartPole, the policy, the given starts,
    base budget and ``refine``) and the given ``[[method]]`` tables, in order."""
    top = {"name": name, **({} if seed is None else {"seed": seed}), "trials": trials,
           "budget_multipliers": list(budget_multipliers)}
    env = {"id": "mcquad/CartPole-v0", "label": "CartPole", "policy": policy, "n_starts": n_starts,
           "budget_base": budget_base, "env_kwargs": {"refine": refine}}
    parts = ["\n".join(_lines(top)), "[[env]]\n" + "\n".join(_lines(env))]
    parts += ["[[method]]\n" + "\n".join(_lines(m)) for m in methods]
    return "\n\n".join(parts) + "\n"
