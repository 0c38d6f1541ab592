"""Policies from outside mcquad: Python callables, Stable-Baselines3 models and ONNX files.

A policy spec is a string:

- ``module:attr`` — ``attr`` of an importable module (``mypkg.policies:greedy``);
- ``path/to/file.py:attr`` — ``attr`` of a Python file, imported under a private name;
- ``sb3:path/to/model.zip`` — a Stable-Baselines3 model (extra ``sb3``), deterministic actions;
- ``onnx:path/to/policy.onnx`` — an ONNX graph run by onnxruntime (extra ``onnx``): its first
  input takes the ``(batch, *obs_shape)`` float32 observations, its first output is the actions.

The attribute of the first two forms is either a policy ``policy(obs, t=None) -> actions`` or a
factory: a class or a function of no arguments that returns one (a callable whose required
parameters are all keyword-free and none is named ``obs`` is called once to build it).

**Batched or single observation.**  mcquad calls every policy on a batch ``(n, *obs_shape)``.
A callable written for one observation ``(*obs_shape,)`` is detected by :func:`as_batched`:
an attribute ``batched = True/False`` on it decides; otherwise it is probed once with two real
observations stacked, and it is taken as batched only when that returns two actions equal to the
ones it returns for each observation alone as a batch of one.  Else it is called row by row.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import sys
from pathlib import Path

import numpy as np

from ..errors import InvalidArgument


def is_spec(name: str) -> bool:
    """True when ``name`` is one of this module's spec forms (not a shipped policy name)."""
    return isinstance(name, str) and (":" in name)


def load_spec(spec: str):
    """The policy ``spec`` names (see the module docstring); InvalidArgument says what is wrong."""
    kind, _, rest = spec.partition(":")
    if not rest:
        raise InvalidArgument(
            f"policy {spec!r}: expected module:attr, file.py:attr, sb3:file.zip or onnx:file.onnx"
        )
    if kind == "sb3":
        return _sb3(rest)
    if kind == "onnx":
        return _onnx(rest)
    return _build(load_attr(spec, "policy"), spec)


def load_attr(spec: str, what: str = "policy"):
    """The object ``module:attr`` or ``path/to/file.py:attr`` names (``what`` names it in errors)."""
    where, _, attr = spec.rpartition(":")
    if not where or not attr:
        raise InvalidArgument(f"{what} {spec!r}: expected module:attr or path/to/file.py:attr")
    return _attr(where, attr, spec, what)


def _attr(where: str, attr: str, spec: str, what: str):
    if where.endswith(".py"):
        path = Path(where)
        if not path.is_file():
            raise InvalidArgument(f"{what} {spec!r}: no file {where!r}")
        # one module per path and content: a file edited since it was loaded is loaded afresh
        key = hashlib.sha256(str(path.resolve()).encode() + b"\0" + path.read_bytes()).hexdigest()[:16]
        name = f"_mcquad_policy_{key}"
        module = sys.modules.get(name)
        if module is None:
            loader_spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(loader_spec)
            try:
                loader_spec.loader.exec_module(module)
            except Exception as e:
                raise InvalidArgument(
                    f"{what} {spec!r}: importing {where!r} failed: {type(e).__name__}: {e}"
                ) from None
            sys.modules[name] = module
    else:
        try:
            module = importlib.import_module(where)
        except ImportError as e:
            raise InvalidArgument(f"{what} {spec!r}: cannot import module {where!r} ({e})") from None
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise InvalidArgument(f"{what} {spec!r}: {where!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def _build(obj, spec: str):
    """``obj`` itself when it takes an observation, else what calling it with no arguments returns."""
    if not callable(obj):
        raise InvalidArgument(f"policy {spec!r} is a {type(obj).__name__}, not a callable")
    if inspect.isclass(obj) or _is_factory(obj):
        try:
            obj = obj()
        except Exception as e:
            raise InvalidArgument(
                f"policy {spec!r}: building the policy failed: {type(e).__name__}: {e}"
            ) from None
        if not callable(obj):
            raise InvalidArgument(
                f"policy {spec!r}: the factory returned a {type(obj).__name__}, not a callable"
            )
    return obj


def _is_factory(fn) -> bool:
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return False
    positional = [
        p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL)
    ]
    return not positional


def _requires(scheme: str, path: str, module: str, package: str, extra: str):
    """The module a ``scheme:path`` policy is loaded with; a missing file is reported first, so
    the message is the same whether or not the extra is installed."""
    if not Path(path).is_file():
        raise InvalidArgument(f"policy {scheme}:{path}: no file {path!r}")
    try:
        return importlib.import_module(module)
    except ImportError:
        raise InvalidArgument(f"policy {scheme}:...: needs {package} (pip install 'mcquad[{extra}]')") from None


def _sb3(path: str):
    sb3 = _requires("sb3", path, "stable_baselines3", "stable-baselines3", "sb3")
    model = None
    errors = []
    # The algorithm is not recorded in a form we can read without unpickling; try each one.
    for name in ("PPO", "SAC", "TD3", "A2C", "DDPG", "DQN"):
        try:
            model = getattr(sb3, name).load(path, device="cpu")
            break
        except Exception as e:  # a mismatched algorithm raises one of many types
            errors.append(f"{name}: {type(e).__name__}")
    if model is None:
        raise InvalidArgument(
            f"policy sb3:{path}: no Stable-Baselines3 algorithm loads it ({'; '.join(errors)})"
        )

    def policy(obs, t=None):
        return model.predict(np.asarray(obs), deterministic=True)[0]

    policy.batched = True
    policy.name = f"sb3:{path}"
    return policy


def _onnx(path: str):
    ort = _requires("onnx", path, "onnxruntime", "onnxruntime", "onnx")
    try:
        session = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    except Exception as e:
        raise InvalidArgument(
            f"policy onnx:{path}: onnxruntime cannot load it ({type(e).__name__}: {e})"
        ) from None
    inp = session.get_inputs()[0].name
    out = session.get_outputs()[0].name

    def policy(obs, t=None):
        return session.run([out], {inp: np.asarray(obs, dtype=np.float32)})[0]

    policy.batched = True
    policy.name = f"onnx:{path}"
    return policy


def _call(policy, obs, t):
    try:
        return policy(obs, t)
    except TypeError as e:
        if "positional argument" not in str(e):
            raise
        return policy(obs)  # a policy(obs) that takes no time


def as_batched(policy, sample_obs: np.ndarray):
    """``policy`` as a batched ``policy(obs (n, *obs_shape), t (n,)) -> actions (n, ...)``.

    ``sample_obs`` (k, *obs_shape), k >= 1: real observations to probe with (see the module
    docstring).  Policies that accept only ``obs`` (no ``t``) are called without it.
    """
    flag = getattr(policy, "batched", None)
    if flag is None:
        flag = _probe(policy, np.asarray(sample_obs))
    if flag:
        return lambda obs, t=None: _call(policy, obs, t)

    def rowwise(obs, t=None):
        tt = [None] * len(obs) if t is None else t
        return np.stack([np.asarray(_call(policy, o, s)) for o, s in zip(obs, tt)])

    return rowwise


def _probe(policy, obs) -> bool:
    """True when ``policy`` handles a batch (the module docstring's rule)."""
    pair = obs[[0, -1]] if len(obs) > 1 else np.concatenate([obs[:1], obs[:1]])
    t = np.zeros(2)
    try:
        both = np.asarray(_call(policy, pair, t))
        ones = [np.asarray(_call(policy, pair[k : k + 1], t[:1])) for k in range(2)]
    except Exception:
        return False
    if both.ndim == 0 or both.shape[0] != 2 or any(o.ndim == 0 or o.shape[0] != 1 for o in ones):
        return False
    return all(np.array_equal(both[k], ones[k][0]) for k in range(2))
