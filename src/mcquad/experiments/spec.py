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

Every spec is checked against its schema when loaded, both as written and with its
``quick`` overrides: an unknown key, a value of the wrong type or out of range, an
unknown method, option or parameter value, a duplicate env or method label, or a
label or name that is not a plain file name is one :class:`InvalidArgument` line
naming the file and the key, raised before anything is collected or written.  The
schema is :data:`TOP_KEYS`, :data:`ENV_KEYS`, :data:`GRID_KEYS` and each method's
declared options; the defaults are the dataclass defaults below, and nowhere else.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path

from ..collect import MAX_HORIZON, MAX_STARTS
from ..envs import env_ids
from ..errors import InvalidArgument
from ..estimator import MAX_BUDGET, MAX_TRIALS
from ..smoothing import MAX_DEGREE
from . import schema
from .methods import METHODS, get_method, resolve

TRUTHS = ("fine-grid", "exact")
REPORTS = ("sweep", "figure1", "figure2", "compare", "coverage")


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
    smooth_rewards: bool = False  # the rewards are smooth (the compare report's smooth-reward target applies)
    paper_h_hat: tuple | None = None  # the paper's printed ĥ(ε) at the spec's paper_tolerances
    paper_true_value: float | None = None  # the true value the paper printed for its policy


@dataclass(frozen=True)
class MethodSpec:
    """One method of a sweep with its parameter grid and fixed options."""

    name: str
    values: tuple
    label: str
    options: dict = field(default_factory=dict)  # e.g. rule, accept

    @property
    def method(self):
        """The registered :class:`~.methods.Method`."""
        return get_method(self.name)


@dataclass(frozen=True)
class SweepSpec:
    name: str
    envs: tuple[EnvSpec, ...]
    methods: tuple[MethodSpec, ...]
    budget_multipliers: tuple[int, ...] = (1,)
    trials: int = 10
    seed: int = 0
    gamma: float = 1.0
    title: str = ""
    report: str = "sweep"  # which report render() writes: one of REPORTS
    skip_missing_policies: bool = False  # reproduce leaves out envs whose policy is not shipped
    paper_tolerances: tuple | None = None  # the tolerances at which the paper printed ĥ(ε)
    raw: dict = field(default_factory=dict, compare=False, repr=False)
    source: str = field(default="", compare=False, repr=False)  # the file it was read from, for messages

    def budgets(self, env: EnvSpec) -> list[int]:
        """The budgets B = budget_base * K of ``env``."""
        return [env.budget_base * k for k in self.budget_multipliers]

    def without_missing_policies(self) -> SweepSpec:
        """This spec less the envs whose policy is not shipped, named in ``raw["envs_left_out"]``."""
        from ..policies import available

        dropped = [e.label for e in self.envs if e.policy not in available()]
        return dataclasses.replace(self, envs=tuple(e for e in self.envs if e.label not in dropped),
                                   raw={**self.raw, "envs_left_out": dropped})

    def with_n_starts(self, n_starts: int) -> SweepSpec:
        """This spec with ``n_starts`` start states for every env, noted in ``raw["n_starts_override"]``."""
        _N_STARTS(n_starts, "n_starts")
        envs = tuple(dataclasses.replace(e, n_starts=n_starts) for e in self.envs)
        return dataclasses.replace(self, envs=envs, raw={**self.raw, "n_starts_override": n_starts})

    def check_runnable(self) -> None:
        """What the schema cannot know, checked before anything is collected: every env's policy is
        shipped and its env can be made with its ``env_kwargs``.  InvalidArgument names the first
        that fails."""
        from ..envs import env_class
        from ..policies import available

        names = available()
        for i, e in enumerate(self.envs):
            where = f"{self.source or self.name}: env[{i}] ({e.label})"
            if e.policy not in names:
                raise InvalidArgument(f"{where}.policy: unknown policy {e.policy!r}; "
                                      f"available: {', '.join(names)}")
            try:
                env_class(e.id)(**e.env_kwargs).close()
            except (TypeError, ValueError) as err:  # InvalidArgument is a ValueError
                raise InvalidArgument(f"{where}.env_kwargs: {err}") from None
            except ImportError as err:
                raise InvalidArgument(f"{where}: cannot make {e.id!r}: {err}") from None


_NAME = schema.path_component()
_POSITIVE = schema.integer(min=1)
_N_STARTS = schema.integer(min=1, max=MAX_STARTS)  # the bounds collect and estimate keep, so that a
_SEED0 = schema.integer(min=0, max=2**62)  # spec past them fails when loaded, before anything is written

ENV_KEYS = {
    "id": schema.choice(env_ids),
    "label": _NAME, "policy": schema.string(), "n_starts": _N_STARTS,
    "budget_base": schema.integer(min=1, max=MAX_BUDGET), "env_kwargs": schema.table(), "seed0": _SEED0,
    "horizon": schema.integer(min=1, max=MAX_HORIZON),
    "smoothing_degree": schema.integer(min=1, max=MAX_DEGREE), "reward_noise": schema.number(min=0.0),
    "truth": schema.choice(TRUTHS),
    "smooth_rewards": schema.boolean(),
    "paper_h_hat": schema.list_of(schema.number(min=0.0, to_float=False)),
    "paper_true_value": schema.number(to_float=False),
    "quick": schema.table(),
}
_ENV_REQUIRED = ("id", "policy", "n_starts", "budget_base")

TOP_KEYS = {
    "name": _NAME, "title": schema.string(), "seed": schema.integer(min=0),
    "trials": schema.integer(min=1, max=MAX_TRIALS), "budget_multipliers": schema.list_of(_POSITIVE),
    "gamma": schema.number(min=0.0, max=1.0, min_open=True),
    "report": schema.choice(REPORTS), "skip_missing_policies": schema.boolean(),
    "paper_tolerances": schema.list_of(schema.number(min=0.0, to_float=False)),
    "env": schema.list_of(schema.table()), "method": schema.list_of(schema.table()), "quick": schema.table(),
}

GRID_KEYS = {"base": schema.number(min=0.0, min_open=True, to_float=False), "k_start": schema.integer(),
             "k_stop": schema.integer(), "k_div": _POSITIVE, "floor": schema.boolean()}
_GRID_DEFAULTS = {"base": 2, "k_div": 1, "floor": False}
_METHOD_KEYS = ("name", "label", "values", "grid")
MAX_GRID = 10_000  # values of one geometric grid


def shipped_specs() -> list[str]:
    """Names of the sweep specs shipped with mcquad (e.g. ``figure1``)."""
    return sorted(p.name[:-5] for p in resources.files(__package__).joinpath("specs").iterdir()
                  if p.name.endswith(".toml"))


def _grid(g: dict, where: str, path: str) -> tuple:
    g = {**_GRID_DEFAULTS,
         **schema.check_keys(g, GRID_KEYS, where, path=path, required=("k_start", "k_stop"))}
    if g["k_stop"] - g["k_start"] >= MAX_GRID:
        raise InvalidArgument(f"{where}: {path} gives more than {MAX_GRID:,} values")
    try:
        vals = [g["base"] ** (k / g["k_div"]) for k in range(g["k_start"], g["k_stop"] + 1)]
    except OverflowError:
        raise InvalidArgument(f"{where}: {path} gives values too large for a float") from None
    if g["floor"]:
        vals = sorted({math.floor(v) for v in vals})
    if not vals:
        raise InvalidArgument(f"{where}: {path} gives no values (k_stop < k_start)")
    return tuple(vals)


def _check_distinct(values, where: str, path: str) -> None:
    """Refuse a value given twice (``4`` and ``4.0``, ``0.0`` and ``-0.0`` are one value): it would run
    the same cells twice, duplicating rows and doubling their trial counts."""
    seen: dict[float, int] = {}
    for i, v in enumerate(values):
        j = seen.setdefault(float(v), i)
        if j != i:
            raise InvalidArgument(f"{where}: {path} gives the value {values[j]!r} twice (at {j} and {i}, as "
                                  f"{values[j]!r} and {v!r}); each value runs once, so give it once")


def _method(m: dict, where: str, path: str) -> MethodSpec:
    if not isinstance(m, dict) or "name" not in m:
        raise InvalidArgument(f"{where}: missing the key {path + '.name'!r}")
    method, alias = _named(m["name"], f"{where}: {path}.name")
    known = {"name": schema.string(), "label": _NAME, "values": schema.list_of(method.check_value),
             "grid": schema.table(), **method.options}
    checked = schema.check_keys(m, known, where, path=path)
    if ("values" in m) == ("grid" in m):
        raise InvalidArgument(f"{where}: {path}: give exactly one of values = [...] and grid = {{...}}")
    if "values" in m:
        values = checked["values"]
    else:
        values = _grid(checked["grid"], where, f"{path}.grid")
        for i, v in enumerate(values):
            method.check_value(v, f"{where}: {path}.grid, value {i}")
    _check_distinct(values, where, f"{path}.{'values' if 'values' in m else 'grid'}")
    options = {k: v for k, v in m.items() if k not in _METHOD_KEYS}  # as written: the jobs see these
    label = m.get("label", m["name"] if not options.get("accept") else f"{m['name']}-{options['accept']}")
    _NAME(label, f"{where}: {path}.label")
    for k, v in alias.items():
        if options.setdefault(k, v) != v:
            raise InvalidArgument(f"{where}: {path}.name {m['name']!r} sets {k} = {v!r}, and {path}.{k} = "
                                  f"{options[k]!r}")
    return MethodSpec(name=method.name, values=values, label=label, options=options)


def _named(name, where: str):
    """``(method, the options its alias sets)`` for a spec's ``name`` (:func:`.methods.resolve`)."""
    schema.string()(name, where)
    try:
        return resolve(name)
    except InvalidArgument:
        schema.choice(lambda: tuple(METHODS))(name, where)  # the spec's own message: file, key, known names
        raise


def _env(e: dict, where: str, path: str) -> EnvSpec:
    checked = schema.check_keys(e, ENV_KEYS, where, path=path, required=_ENV_REQUIRED)
    checked.pop("quick", None)
    if "label" not in checked:
        label = checked["id"].split("/")[-1].split("-")[0]
        checked["label"] = _NAME(label, f"{where}: {path}.label (from id)")
    if checked.get("truth") == "exact":
        from ..envs import env_class

        if not hasattr(env_class(checked["id"]), "true_value_of"):
            raise InvalidArgument(f"{where}: {path}.truth: 'exact' needs an env with a closed-form value; "
                                  f"{checked['id']!r} has none")
    return EnvSpec(**checked)


def _merge(base: dict, override: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in override.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _unique(labels: list[str], what: str, where: str) -> None:
    seen = set()
    for label in labels:
        if label in seen:
            raise InvalidArgument(f"{where}: two {what} are labelled {label!r}; give each a distinct label")
        seen.add(label)


def _build(data: dict, *, quick: bool, name: str, where: str) -> SweepSpec:
    top = schema.check_keys(data, TOP_KEYS, where, required=("env", "method"))
    if quick:
        data = _merge({k: v for k, v in data.items() if k != "quick"}, top.get("quick", {}))
        where = f"{where} (quick)"
        top = schema.check_keys(data, {k: c for k, c in TOP_KEYS.items() if k != "quick"}, where,
                                required=("env", "method"))
    envs = []
    for i, e in enumerate(top["env"]):
        if quick and "quick" in e:
            schema.check_keys(e["quick"], {k: c for k, c in ENV_KEYS.items() if k != "quick"}, where,
                              path=f"env[{i}].quick")
            e = _merge(e, e["quick"])
        envs.append(_env(e, where, f"env[{i}]"))
    methods = [_method(m, where, f"method[{i}]") for i, m in enumerate(top["method"])]
    _unique([e.label for e in envs], "envs", where)
    _unique([m.label for m in methods], "methods", where)
    for i, e in enumerate(envs):
        top_budget = e.budget_base * max(top.get("budget_multipliers", (1,)))
        if top_budget > MAX_BUDGET:
            raise InvalidArgument(f"{where}: env[{i}].budget_base times the largest budget_multipliers entry is "
                                  f"{top_budget:,}; a budget must be at most {MAX_BUDGET:,} (2**40)")
    tols = top.get("paper_tolerances")
    for i, e in enumerate(envs):
        if e.paper_h_hat is not None and (tols is None or len(e.paper_h_hat) != len(tols)):
            raise InvalidArgument(f"{where}: env[{i}].paper_h_hat needs one value per paper_tolerances entry")
    given = {k: v for k, v in top.items() if k in {f.name for f in fields(SweepSpec)}}
    spec = SweepSpec(**{"name": name, **given, "envs": tuple(envs), "methods": tuple(methods)})
    _NAME(spec.name, f"{where}: name")
    return spec


def parse_spec(data: dict, *, quick: bool = False, name: str = "sweep",
               source: str | None = None) -> SweepSpec:
    """Build a :class:`SweepSpec` from a TOML table (``quick`` applies the quick overrides).

    Both the spec as written and its quick version are checked, whichever is asked for, so a
    mistake in either is reported at once; ``source`` (the file) prefixes every message.
    """
    where = source or f"sweep spec {name!r}"
    raw = copy.deepcopy(data)
    written = _build(data, quick=False, name=name, where=where)
    reduced = _build(data, quick=True, name=name, where=where)
    spec = reduced if quick else written
    return dataclasses.replace(spec, raw=raw, source=where)


def load_spec(name_or_path, *, quick: bool = False) -> SweepSpec:
    """A shipped spec by name (``"figure1"``) or a TOML file by path."""
    p = Path(str(name_or_path))
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise InvalidArgument(f"no sweep spec file {str(p)!r}")
        try:
            text = p.read_text()
        except (OSError, UnicodeDecodeError) as e:
            raise InvalidArgument(f"cannot read the sweep spec {str(p)!r}: {e}") from None
        name, source = p.stem, str(p)
    else:
        name = str(name_or_path)
        f = resources.files(__package__).joinpath("specs", f"{name}.toml")
        if not f.is_file():
            raise InvalidArgument(f"unknown sweep spec {name!r}; shipped: {', '.join(shipped_specs())}")
        text = f.read_text()
        source = f"{name}.toml"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InvalidArgument(f"{source}: not valid TOML: {e}") from None
    return parse_spec(data, quick=quick, name=name, source=source)
