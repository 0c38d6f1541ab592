"""Sweep specs are checked against their schema when loaded: every mistake is one line naming file and key."""

import copy
import dataclasses
import tomllib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mcquad.cli import main
from mcquad.errors import InvalidArgument
from mcquad.experiments.spec import ENV_KEYS, GRID_KEYS, TOP_KEYS, EnvSpec, SweepSpec, load_spec, parse_spec
from mcquad.testing.specs import cartpole_sweep

BASE = cartpole_sweep("t", trials=3, n_starts=4, budget_base=300, refine=2, methods=[
    {"name": "uniform", "values": [1, 4]}, {"name": "adaptive", "accept": "fine", "values": [0, 0.5]}])

ENV2 = """
[[env]]
id = "mcquad/CartPole-v0"
policy = "cartpole/drop"
n_starts = 4
budget_base = 300
"""


def _edit(old: str, new: str, text: str = BASE) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


# (what is wrong, the spec's text, what the message must say besides the file name)
BAD = [
    # a value given twice would run its cells twice: duplicated rows, doubled trial counts
    ("duplicate value", _edit("values = [1, 4]", "values = [4, 4]"), "method[0].values gives the value 4 twice"),
    ("duplicate as int and float", _edit("values = [1, 4]", "values = [4, 1, 4.0]"), "gives the value 4 twice"),
    ("zero and minus zero", _edit("values = [0, 0.5]", "values = [0.0, -0.0]"),
     "method[1].values gives the value 0.0 twice"),
    ("grid of one value", _edit("values = [1, 4]", "grid = { base = 1.0, k_start = 0, k_stop = 2 }"),
     "method[0].grid gives the value 1.0 twice"),
    ("misspelled top key", _edit("trials = 3", "trails = 3"),
     "unknown key 'trails' (did you mean 'trials'?)"),
    ("misspelled env key", _edit("n_starts = 4", "n_starts = 4\nhorizn = 100"),
     "unknown key 'env[0].horizn'"),
    ("string for an int", _edit("trials = 3", 'trials = "three"'), "trials: must be an integer"),
    ("string for a table", _edit("env_kwargs = { refine = 2 }", 'env_kwargs = "refine=20"'),
     "env[0].env_kwargs: must be a table"),
    ("boolean among numbers", _edit("[1, 2]", "[1, true]"), "budget_multipliers[1]: must be an integer"),
    ("boolean for a float", _edit("n_starts = 4", "n_starts = 4\nreward_noise = true"),
     "env[0].reward_noise: must be a finite number"),
    ("float for an int", _edit("n_starts = 4", "n_starts = 5.9"), "env[0].n_starts: must be an integer"),
    ("non-integer budget_base", _edit("budget_base = 300", "budget_base = 300.5"),
     "env[0].budget_base: must be an integer"),
    ("unknown truth", _edit("n_starts = 4", 'n_starts = 4\ntruth = "exakt"'), "env[0].truth: must be one of"),
    ("exact truth without one", _edit("n_starts = 4", 'n_starts = 4\ntruth = "exact"'),
     "env[0].truth: 'exact' needs an env with a closed-form value"),
    ("negative noise", _edit("n_starts = 4", "n_starts = 4\nreward_noise = -0.1"),
     "env[0].reward_noise: must be >= 0"),
    ("unknown env", _edit("mcquad/CartPole-v0", "mcquad/CartPol-v0"), "env[0].id: must be one of"),
    ("misspelled method option", _edit('accept = "fine"', 'acept = "fine"'),
     "unknown key 'method[1].acept' (did you mean 'method[1].accept'?)"),
    ("bad option value", _edit('accept = "fine"', 'accept = "coarsest"'), "method[1].accept: must be one of"),
    ("unknown rule", _edit('accept = "fine"', 'rule = "simsons"'), "method[1].rule: must be one of"),
    ("unknown method", _edit('name = "uniform"', 'name = "unifrom"'), "method[0].name: must be one of"),
    ("bad parameter", _edit("values = [1, 4]", "values = [0, 4]"), "method[0].values[0]: must be >= 1"),
    ("fractional h", _edit("values = [1, 4]", "values = [1, 8.7]"),
     "method[0].values[1]: must be an integer"),
    ("bad grid parameter", _edit("values = [1, 4]", "grid = { k_start = -2, k_stop = 2 }"),
     "method[0].grid, value 0: must be an integer"),
    ("grid typo", _edit("values = [1, 4]", "grid = { k_start = 0, k_stopp = 2 }"),
     "unknown key 'method[0].grid.k_stopp'"),
    ("grid overflow", _edit("values = [1, 4]", "grid = { base = 10, k_start = 0, k_stop = 400 }"),
     "method[0].grid gives values too large for a float"),
    ("huge grid", _edit("values = [1, 4]", "grid = { k_start = 0, k_stop = 100000000 }"),
     "method[0].grid gives more than 10,000 values"),
    ("values and grid", _edit("values = [1, 4]", "values = [1]\ngrid = { k_start = 0, k_stop = 2 }"),
     "method[0]: give exactly one of values"),
    ("gamma above 1", _edit("trials = 3", "trials = 3\ngamma = 1.5"), "gamma: must be <= 1"),
    ("gamma 0", _edit("trials = 3", "trials = 3\ngamma = 0"), "gamma: must be > 0"),
    ("same id, no label", BASE + ENV2 + "env_kwargs = { refine = 3 }\n" + ENV2,
     "two envs are labelled 'CartPole'"),
    ("duplicate label", _edit('label = "CartPole"', 'label = "C"') + ENV2 + 'label = "C"\n', "labelled 'C'"),
    ("duplicate method label", BASE + '\n[[method]]\nname = "uniform"\nvalues = [2]\n', "labelled 'uniform'"),
    ("label with ..", _edit('label = "CartPole"', 'label = "../up"'),
     "env[0].label: must be a non-empty name"),
    ("empty label", _edit('label = "CartPole"', 'label = ""'), "env[0].label: must be a non-empty name"),
    ("label with NUL", _edit('label = "CartPole"', 'label = "a\\u0000b"'), "env[0].label"),
    ("method label with /", _edit('accept = "fine"', 'accept = "fine"\nlabel = "a/b"'), "method[1].label"),
    ("name ..", _edit('name = "t"', 'name = ".."'), "name: must be a non-empty name"),
    ("quick typo, caught without --quick", BASE + "\n[quick]\ntrails = 2\n", "(quick): unknown key 'trails'"),
    ("quick env typo",
     _edit("env_kwargs = { refine = 2 }", "env_kwargs = { refine = 2 }\nquick = { n_start = 2 }"),
     "unknown key 'env[0].quick.n_start'"),
    ("mlmc option out of range", BASE + '\n[[method]]\nname = "mlmc"\nfine_fraction = 1.5\nvalues = [3]\n',
     "method[2].fine_fraction: must be < 1"),
    ("auto parameter out of range", BASE + '\n[[method]]\nname = "auto"\nvalues = [1.2]\n',
     "method[2].values[0]: must be < 1"),
    ("no env", "\n".join(line for line in BASE.splitlines() if "env" not in line and "CartPole" not in line
                         and "n_starts" not in line and "budget_base" not in line and "policy" not in line),
     "missing the key 'env'"),
]


@pytest.mark.parametrize("what, text, message", BAD, ids=[b[0] for b in BAD])
def test_a_bad_spec_is_one_line_naming_file_and_key(tmp_path, what, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InvalidArgument) as e:
        load_spec(path)
    msg = str(e.value)
    assert msg.startswith(str(path)) and message in msg and "\n" not in msg, msg


def test_bad_spec_fails_before_anything_is_written(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(_edit('accept = "fine"', 'acept = "fine"'))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet", "--engine", "serial"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "acept" in err and str(path) in err
    assert not out.exists()


@pytest.mark.parametrize("old, new, message", [
    ("n_starts = 4", "n_starts = 100000000000", "env[0].n_starts: must be <= 100,000,000"),
    ("n_starts = 4", "n_starts = 4\nhorizon = 1000000000000", "env[0].horizon: must be <= 1,000,000,000"),
    ("n_starts = 4", "n_starts = 4\nseed0 = 9223372036854775807", "env[0].seed0: must be <= "),
    ("trials = 3", "trials = 100000000000", "trials: must be <= 10,000,000"),
    ("budget_base = 300", "budget_base = 100000000000000", "env[0].budget_base: must be <= "),
    ("[1, 2]", "[1, 100000000000000]", "a budget must be at most 1,099,511,627,776"),
    ("n_starts = 4", "n_starts = 4\nsmoothing_degree = 1000000000", "env[0].smoothing_degree: must be <= 32"),
])
def test_a_spec_beyond_the_commands_bounds_fails_before_anything_is_written(tmp_path, capsys, old, new, message):
    """The bounds collect and estimate keep hold for a spec too, when it is loaded: one line, no output (not a
    marked output holding a run.json, an hour of trials, or a budget's draws filling the memory)."""
    path = tmp_path / "big.toml"
    path.write_text(_edit(old, new))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet", "--engine", "serial"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not out.exists()


def test_the_good_spec_and_its_defaults(tmp_path):
    path = tmp_path / "good.toml"
    path.write_text(BASE.replace("trials = 3\n", "").replace("budget_multipliers = [1, 2]\n", ""))
    spec = load_spec(path)
    defaults = {f.name: f.default for f in dataclasses.fields(SweepSpec)}
    assert spec.trials == defaults["trials"] and spec.budget_multipliers == defaults["budget_multipliers"]
    assert spec.gamma == defaults["gamma"] and spec.report == "sweep" and spec.name == "t"
    env = spec.envs[0]
    env_defaults = {f.name: f.default for f in dataclasses.fields(EnvSpec)}
    assert (env.seed0, env.truth, env.reward_noise) == (env_defaults["seed0"], env_defaults["truth"],
                                                        env_defaults["reward_noise"])
    assert [m.label for m in spec.methods] == ["uniform", "adaptive-fine"]
    assert spec.methods[1].options == {"accept": "fine"}


def test_same_id_with_distinct_labels_is_fine():
    envs = [dict(id="mcquad/CartPole-v0", policy="cartpole/drop", n_starts=2, budget_base=9, label=f"C{k}",
                 env_kwargs={"refine": k}) for k in (1, 2)]
    spec = parse_spec({"env": envs,
                       "method": [{"name": "uniform", "values": [1]}]})
    assert [e.label for e in spec.envs] == ["C1", "C2"]


def test_shipped_specs_load_in_both_versions():
    from mcquad.experiments.spec import shipped_specs

    for name in shipped_specs():
        for quick in (False, True):
            assert load_spec(name, quick=quick).name == name


@pytest.mark.parametrize("old, new, message", [
    ('policy = "cartpole/drop"', 'policy = "cartpole/dorp"',
     "env[0] (CartPole).policy: unknown policy 'cartpole/dorp'"),
    ("{ refine = 2 }", "{ refin = 2 }", "env[0] (CartPole).env_kwargs: "),
    ("{ refine = 2 }", '{ refine = 2, reward = "smoth" }',
     "env[0] (CartPole).env_kwargs: unknown reward 'smoth'"),
])
def test_what_the_schema_cannot_know_fails_before_anything_is_written(tmp_path, capsys, old, new, message):
    path = tmp_path / "bad.toml"
    path.write_text(_edit(old, new))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet", "--engine", "serial"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{path}: {message}" in err, err
    assert not out.exists()


def test_design_lists_the_schema():
    """docs/DESIGN.md's table of spec keys names exactly the keys the schema accepts."""
    import re
    from pathlib import Path

    from mcquad.experiments.methods import METHODS
    from mcquad.experiments.spec import ENV_KEYS, GRID_KEYS, TOP_KEYS

    design = (Path(__file__).parents[2] / "docs" / "DESIGN.md").read_text()
    rows = {line.split("|")[1].strip(): line.split("|")[2] for line in design.splitlines()
            if line.startswith("| top level") or line.startswith("| `[[")}
    top = rows["top level"].split("quick (")[0]

    def keys(text):
        return set(re.findall(r"`(\w+)`", text))

    assert keys(top) | {"quick"} == set(TOP_KEYS)
    assert keys(rows["`[[env]]`"]) - {"exact"} == set(ENV_KEYS)  # `exact`: a value of truth
    options = rows["`[[method]]`"].split("options:")[1]
    for part in options.split(";"):
        name, *opts = re.findall(r"(\w+)", part.replace("`", ""))
        assert set(opts) == set(METHODS[name].options), name
    assert set(re.findall(r"grid = \{([^}]*)\}", rows["`[[method]]`"])[0].replace(" ", "").split(",")) \
        == set(GRID_KEYS)


# -- fuzzed specs: a spec either loads or is refused with one InvalidArgument line naming the file --

SOURCE = "fuzz.toml"
VALID = tomllib.loads(BASE)

NAMES = ["", "..", ".", "a/b", "x\0y", "fine", "coarse", "simpson", "exact", "mcquad/CartPole-v0", "uniform"]
scalars = st.one_of(st.booleans(), st.integers(-2**70, 2**70), st.integers(-3, 40),
                    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.5, 1e300, -0.0]),
                    st.text(max_size=8), st.sampled_from(NAMES))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)), max_leaves=8)
keys = st.one_of(st.sampled_from(sorted(set(TOP_KEYS) | set(ENV_KEYS) | set(GRID_KEYS)
                                        | {"values", "grid", "rule", "accept", "name", "label", "tol"})),
                 st.text(max_size=8))
places = st.sampled_from(["top", "env", "method0", "method1", "quick"])
edits = st.lists(st.tuples(places, keys, st.one_of(values, st.none())), min_size=1, max_size=4)


def _first(data: dict, key: str, last: bool = False):
    items = data.get(key)
    return items[-1 if last else 0] if isinstance(items, list) and items else None


def _apply(data: dict, place: str, key: str, value) -> None:
    table = {"top": data, "env": _first(data, "env"), "method0": _first(data, "method"),
             "method1": _first(data, "method", last=True), "quick": data.get("quick")}[place]
    if place == "quick" and "quick" not in data:
        table = data["quick"] = {}
    if not isinstance(table, dict):
        return
    if value is None:  # TOML has no null: None means the key is removed
        table.pop(key, None)
    else:
        table[key] = value


def _check(edits_) -> None:
    data = copy.deepcopy(VALID)
    for place, key, value in edits_:
        _apply(data, place, key, value)
    try:
        spec = parse_spec(data, source=SOURCE)
    except InvalidArgument as e:
        msg = str(e)
        assert msg.startswith(SOURCE) and "\n" not in msg, msg
        return
    assert isinstance(spec, SweepSpec)
    for label in [e.label for e in spec.envs] + [m.label for m in spec.methods] + [spec.name]:
        assert label and "/" not in label and "\0" not in label and label not in (".", "..")


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(edits)
def test_fuzzed_spec_loads_or_is_one_line(edits_):
    _check(edits_)


@pytest.mark.slow
@settings(max_examples=20_000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(edits)
def test_long_fuzz_specs(edits_):
    _check(edits_)
