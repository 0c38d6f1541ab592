"""Sweep specifications: TOML files, the paper's figures ship as named specs.

A spec names environments (with the policy and data to collect), methods with
their parameter grids, budgets ``B = budget_base * K`` for each multiplier K,
the number of trials and the experiment seed.  ``quick`` tables (top level and
per env) override fields for a reduced run.  See ``specs/figure1.toml``.

A parameter grid is either an explicit list ``values = [...]`` or a
geometric ``grid = {base = 2, k_start = -6, k_stop = 24, k_div = 2, floor = false}``
meaning ``base ** (k / k_div)`` for integer k in ``[k_start, k_stop]``
(with ``floor = true`` the values are floored and de-duplicated, the paper's
``h = floor(2^(k/4))``).
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from ..errors import InvalidArgument


@dataclass(frozen=True)
class EnvSpec:
    """One environment of a sweep and the data to collect for it."""

    id: str
    label: str
    policy: str
    n_starts: int
    budget_base: int
    env_kwargs: dict = field(default_factory=dict)
    seed0: int = 0
    horizon: int | None = None
    smoothing_degree: int | None = None  # None: raw rewards
    reward_noise: float = 0.0  # std of Gaussian observation noise added to rewards (0: none)
    truth: str = "fine-grid"  # or "exact" for envs with a closed-form value


@dataclass(frozen=True)
class MethodSpec:
    """One method of a sweep with its parameter grid and fixed options."""

    name: str
    values: tuple
    label: str
    options: dict = field(default_factory=dict)  # e.g. rule, accept


@dataclass(frozen=True)
class SweepSpec:
    name: str
    envs: tuple[EnvSpec, ...]
    methods: tuple[MethodSpec, ...]
    budget_multipliers: tuple[int, ...]
    trials: int
    seed: int = 0
    gamma: float = 1.0
    title: str = ""
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    def budgets(self, env: EnvSpec) -> list[int]:
        """The budgets B = budget_base * K of ``env``."""
        return [env.budget_base * k for k in self.budget_multipliers]


def shipped_specs() -> list[str]:
    """Names of the sweep specs shipped with mcquad (e.g. ``figure1``)."""
    return sorted(p.name[:-5] for p in resources.files(__package__).joinpath("specs").iterdir()
                  if p.name.endswith(".toml"))


def _grid(method: dict, where: str) -> tuple:
    if "values" in method:
        values = method["values"]
        if not isinstance(values, list) or not values:
            raise InvalidArgument(f"{where}: values must be a non-empty list")
        return tuple(values)
    g = method.get("grid")
    if not isinstance(g, dict):
        raise InvalidArgument(f"{where}: give values = [...] or grid = {{...}}")
    base, k0, k1, div = g.get("base", 2), g["k_start"], g["k_stop"], g.get("k_div", 1)
    vals = [base ** (k / div) for k in range(k0, k1 + 1)]
    if g.get("floor", False):
        vals = sorted({math.floor(v) for v in vals})
    return tuple(vals)


def _merge(base: dict, override: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in override.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def parse_spec(data: dict, *, quick: bool = False, name: str = "sweep") -> SweepSpec:
    """Build a :class:`SweepSpec` from a TOML table (``quick`` applies the quick overrides)."""
    raw = copy.deepcopy(data)
    if quick:
        data = _merge({k: v for k, v in data.items() if k != "quick"}, data.get("quick", {}))
    try:
        envs = []
        for i, e in enumerate(data["env"]):
            if quick and "quick" in e:
                e = _merge(e, e["quick"])
            envs.append(EnvSpec(
                id=e["id"], label=e.get("label", e["id"].split("/")[-1].split("-")[0]),
                policy=e["policy"], n_starts=int(e["n_starts"]), budget_base=int(e["budget_base"]),
                env_kwargs=dict(e.get("env_kwargs", {})), seed0=int(e.get("seed0", 0)),
                horizon=e.get("horizon"), smoothing_degree=e.get("smoothing_degree"),
                reward_noise=float(e.get("reward_noise", 0.0)), truth=e.get("truth", "fine-grid")))
        methods = []
        for i, m in enumerate(data["method"]):
            options = {k: v for k, v in m.items() if k not in ("name", "values", "grid", "label")}
            label = m.get("label", m["name"] if not options.get("accept") else f"{m['name']}-{options['accept']}")
            methods.append(MethodSpec(name=m["name"], values=_grid(m, f"method {m['name']!r}"),
                                      label=label, options=options))
    except KeyError as e:
        raise InvalidArgument(f"sweep spec {name!r} is missing the key {e.args[0]!r}") from None
    labels = [m.label for m in methods]
    if len(set(labels)) != len(labels):
        raise InvalidArgument(f"sweep spec {name!r}: method labels must be unique, got {labels}")
    spec = SweepSpec(name=data.get("name", name), envs=tuple(envs), methods=tuple(methods),
                     budget_multipliers=tuple(int(k) for k in data.get("budget_multipliers", [1])),
                     trials=int(data.get("trials", 10)), seed=int(data.get("seed", 0)),
                     gamma=float(data.get("gamma", 1.0)), title=data.get("title", ""), raw=raw)
    if spec.trials < 1:
        raise InvalidArgument(f"trials must be >= 1, got {spec.trials}")
    if any(k < 1 for k in spec.budget_multipliers) or any(e.budget_base < 1 for e in spec.envs):
        raise InvalidArgument("budgets must be positive")
    return spec


def load_spec(name_or_path, *, quick: bool = False) -> SweepSpec:
    """A shipped spec by name (``"figure1"``) or a TOML file by path."""
    p = Path(str(name_or_path))
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise InvalidArgument(f"no sweep spec file {str(p)!r}")
        text = p.read_text()
        name = p.stem
    else:
        name = str(name_or_path)
        f = resources.files(__package__).joinpath("specs", f"{name}.toml")
        if not f.is_file():
            raise InvalidArgument(f"unknown sweep spec {name!r}; shipped: {', '.join(shipped_specs())}")
        text = f.read_text()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InvalidArgument(f"sweep spec {name!r} is not valid TOML: {e}") from None
    return parse_spec(data, quick=quick, name=name)
