"""Policies from outside mcquad: Python callables, Stable-Baselines3 models and ONNX files.

A policy spec is a string:

- ``module:attr`` — ``attr`` of an importable module (``mypkg.policies:greedy``);
- ``path/to/file.py:attr`` — ``attr`` of a Python file, imported under a private name;
- ``sb3:path/to/model.zip`` — a Stable-Baselines3 model of any algorithm (extra ``sb3``), its
  deterministic actions unless ``deterministic=False``;
- ``onnx:path/to/policy.onnx`` — an ONNX graph run by onnxruntime (extra ``onnx``): its first
  input takes the ``(batch, *obs_shape)`` float32 observations, its first output is the actions;
  a graph exported with a fixed batch size k is run on batches of k (the last one padded).

Objects are taken as users have them (:func:`wrap`): a callable; a Stable-Baselines3 model or
policy object (``model.predict``); a torch ``nn.Module`` (numpy in, numpy out, no gradient).

The attribute of the first two forms is either a policy ``policy(obs, t=None) -> actions`` or a
factory: a class or a function of no arguments that returns one (a callable whose required
parameters are all keyword-free and none is named ``obs`` is called once to build it).

**Batched or single observation.**  mcquad calls every policy on a batch ``(n, *obs_shape)``.
Whether a callable takes one is decided, in this order, by ``wrap(..., batched=True/False)`` (and
``evaluate``'s ``batched=``), by an attribute ``batched = True/False`` on it, or by its shapes: on the
first call it is given 2 and then 3 real observations stacked, and it is batched when it returns 2
and 3 actions of one shape (values are never compared, so a noisy or torch policy is judged
right).  Else it is called row by row.

**Arguments.**  ``fn(obs)``, ``fn(obs, t)`` (``t`` (n,) simulated seconds) and a keyword ``rng``
are read from the signature; a policy with ``rng`` gets a ``numpy.random.Generator``
(``evaluate`` derives it from its seed: same seed, same value).  An exception a policy raises is
one line naming the policy, the observations' shape and the exception.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from ..errors import InvalidArgument, McquadError


def is_spec(name: str) -> bool:
    """True when ``name`` is one of this module's spec forms (not a shipped policy name)."""
    return isinstance(name, str) and (":" in name)


def load_policy_spec(spec: str, *, deterministic: bool = True):
    """The policy ``spec`` names (see the module docstring); InvalidArgument says what is wrong.

    deterministic : for ``sb3:``, whether the model's actions are its deterministic ones.
    """
    kind, _, rest = spec.partition(":")
    if not rest:
        raise InvalidArgument(
            f"policy {spec!r}: expected module:attr, file.py:attr, sb3:file.zip or onnx:file.onnx"
        )
    if kind == "sb3":
        return _sb3(rest, deterministic)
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


def _sb3(path: str, deterministic: bool = True):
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
    return _sb3_policy(model, f"sb3:{path}", deterministic)


def _is_sb3(obj) -> bool:
    """A Stable-Baselines3 model or policy object (any algorithm, a subclass of one included)."""
    return callable(getattr(obj, "predict", None)) and any(
        c.__module__.startswith("stable_baselines3") for c in type(obj).__mro__)


def _sb3_policy(model, name: str, deterministic: bool = True) -> Policy:
    def predict(obs):
        return model.predict(np.asarray(obs), deterministic=deterministic)[0]

    return Policy(predict, name, batched=True, observation_space=getattr(model, "observation_space", None),
                  action_space=getattr(model, "action_space", None))


def _is_torch_module(obj) -> bool:
    torch = sys.modules.get("torch")  # never imported here: a module exists only if torch is loaded
    return torch is not None and isinstance(obj, torch.nn.Module)


def _torch_policy(module, name: str) -> Policy:
    """A torch ``nn.Module`` as a NumPy policy: observations in the dtype and on the device of its
    parameters, no gradient, the output (or its first element) back as an array."""
    torch = sys.modules["torch"]
    p = next(iter(module.parameters()), None)
    dtype, device = (p.dtype, p.device) if p is not None else (torch.float32, "cpu")

    def forward(obs):
        with torch.no_grad():
            out = module(torch.as_tensor(np.asarray(obs), dtype=dtype, device=device))
        if isinstance(out, (tuple, list)):
            out = out[0]
        return out.detach().cpu().numpy()

    return Policy(forward, name, batched=True)


def _onnx(path: str):
    ort = _requires("onnx", path, "onnxruntime", "onnxruntime", "onnx")
    try:
        session = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    except Exception as e:
        raise InvalidArgument(
            f"policy onnx:{path}: onnxruntime cannot load it ({type(e).__name__}: {e})"
        ) from None
    first = session.get_inputs()[0]
    inp, out = first.name, session.get_outputs()[0].name
    dtype = np.float64 if first.type == "tensor(double)" else np.float32
    shape = list(first.shape or [])
    k = shape[0] if shape and isinstance(shape[0], int) and shape[0] > 0 else None  # a fixed batch size
    obs_shape = tuple(shape[1:]) if len(shape) > 1 and all(isinstance(d, int) for d in shape[1:]) else None

    def run(obs):
        x = np.asarray(obs, dtype=dtype)
        if k is None:
            return session.run([out], {inp: x})[0]
        parts = []
        for i in range(0, len(x), k):
            chunk = x[i : i + k]
            pad = k - len(chunk)
            if pad:  # the graph takes exactly k rows: repeat the last, drop its actions
                chunk = np.concatenate([chunk, np.repeat(chunk[-1:], pad, axis=0)])
            parts.append(session.run([out], {inp: chunk})[0][: k - pad])
        return np.concatenate(parts)

    space = None if obs_shape is None else SimpleNamespace(shape=obs_shape)
    return Policy(run, f"onnx:{path}", batched=True, observation_space=space)


# -- policies as mcquad calls them ----------------------------------------------------------------


def policy_name(policy) -> str:
    """How ``policy`` is named in results and errors: its spec, its ``name``, or its qualified name."""
    if isinstance(policy, str):
        return policy
    name = getattr(policy, "name", None)
    if isinstance(name, str):
        return name
    if hasattr(policy, "__qualname__"):  # a function or a class
        return f"{getattr(policy, '__module__', '?')}:{policy.__qualname__}"
    cls = type(policy)
    return f"{cls.__module__}:{cls.__qualname__}"


def _signature(fn) -> tuple[bool | None, bool]:
    """``(takes t, takes rng)`` from ``fn``'s signature (``takes t`` None when it cannot be read)."""
    try:
        params = list(inspect.signature(fn).parameters.values())
    except (TypeError, ValueError):
        return None, False
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    takes_t = len(positional) >= 2 or any(p.kind == p.VAR_POSITIONAL for p in params)
    takes_rng = any(p.name == "rng" and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) for p in params)
    if takes_rng and len(positional) >= 2 and positional[1].name == "rng":
        takes_t = False  # fn(obs, rng=None): its second parameter is the generator, not t
    return takes_t, takes_rng


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


class Policy:
    """A user's policy as mcquad calls it: ``policy(obs (n, *obs_shape), t (n,) or None) -> actions``.

    fn : the user's callable, ``fn(obs)`` or ``fn(obs, t)``, with or without a keyword ``rng``
        (its parameters are read once from its signature).
    name : how errors and results name it.
    batched : True (``fn`` takes a batch), False (one observation at a time), or None: decided on
        the first call by the shapes ``fn`` returns (the module docstring).
    rng : the ``numpy.random.Generator`` given as ``rng=`` when ``fn`` takes one.
    observation_space, action_space : the spaces ``fn`` was made for, when known (SB3 models, ONNX
        graphs), so that an env of other shapes is refused before simulating (:meth:`check_spaces`).
    """

    def __init__(self, fn, name: str, *, batched=None, rng=None, observation_space=None, action_space=None):
        self.fn, self.name, self.batched = fn, name, batched
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.observation_space, self.action_space = observation_space, action_space
        self.env = ""
        self._takes_t, self._takes_rng = _signature(fn)

    def call(self, obs, t):
        """One call of ``fn`` as it is written (on a batch or on one observation)."""
        kw = {"rng": self.rng} if self._takes_rng else {}
        try:
            if self._takes_t is None:  # a signature Python cannot read: with t, else without
                try:
                    return self.fn(obs, t, **kw)
                except TypeError as e:
                    if "positional argument" not in str(e):
                        raise
                    return self.fn(obs, **kw)
            return self.fn(obs, t, **kw) if self._takes_t else self.fn(obs, **kw)
        except McquadError:
            raise
        except Exception as e:
            where = f" from env {self.env!r}" if self.env else ""
            raise InvalidArgument(f"policy {self.name!r} raised {type(e).__name__} on observations of shape "
                                  f"{np.shape(obs)}{where}: {_one_line(e)}") from None

    def __call__(self, obs, t=None):
        obs = np.asarray(obs)
        if self.batched is None:
            self.batched = _probe(self, obs)
        if self.batched:
            return self.call(obs, t)
        tt = [None] * len(obs) if t is None else t
        return np.stack([np.asarray(self.call(o, s)) for o, s in zip(obs, tt)])

    def check_spaces(self, observation_space, action_space, env_id: str) -> None:
        """Refuse an env whose spaces' shapes are not the policy's own (one line naming both)."""
        self.env = env_id
        for what, mine, theirs in (("observations", self.observation_space, observation_space),
                                   ("actions", self.action_space, action_space)):
            a, b = getattr(mine, "shape", None), getattr(theirs, "shape", None)
            if mine is not None and theirs is not None and tuple(a or ()) != tuple(b or ()):
                raise InvalidArgument(f"policy {self.name!r} takes {what} of shape {tuple(a)}, but env "
                                      f"{env_id!r} has {what} of shape {tuple(b)}")

    def __repr__(self) -> str:
        return f"Policy({self.name!r}, batched={self.batched})"


def wrap(policy, *, batched: bool | None = None, deterministic: bool = True, rng=None,
         name: str | None = None) -> Policy:
    """``policy`` as a :class:`Policy`: a callable, an SB3 model or a torch module (a name or spec is
    loaded first, by :func:`mcquad.policies.load`).

    batched : overrides the policy's own ``batched`` attribute and the detection by shapes.
    deterministic : an SB3 model's deterministic actions (default) or sampled ones.
    rng : the generator a policy with an ``rng`` keyword receives (default: seeded 0).
    name : how results and errors name it (default: :func:`policy_name`).
    """
    if batched is not None and not isinstance(batched, bool):
        raise InvalidArgument(f"batched must be True, False or None, got {batched!r}")
    if not isinstance(deterministic, bool):
        raise InvalidArgument(f"deterministic must be True or False, got {deterministic!r}")
    name = name or policy_name(policy)
    if isinstance(policy, str):
        raise InvalidArgument(f"policy {policy!r}: load a name or spec with mcquad.policies.load first")
    if isinstance(policy, Policy):
        out = Policy(policy.fn, policy.name, batched=policy.batched, rng=rng if rng is not None else policy.rng,
                     observation_space=policy.observation_space, action_space=policy.action_space)
    elif _is_sb3(policy):
        out = _sb3_policy(policy, name, deterministic)
    elif _is_torch_module(policy):
        out = _torch_policy(policy, name)
    elif callable(policy):
        flag = getattr(policy, "batched", None)
        out = Policy(policy, name, batched=flag if isinstance(flag, bool) else None,
                     observation_space=getattr(policy, "observation_space", None),
                     action_space=getattr(policy, "action_space", None))
    else:
        raise InvalidArgument(f"policy {name!r} is a {type(policy).__name__}: expected a callable, a "
                              "Stable-Baselines3 model or a torch nn.Module")
    if batched is not None:
        out.batched = batched
    if rng is not None:
        out.rng = rng
    return out


def as_batched(policy, sample_obs: np.ndarray | None = None) -> Policy:
    """``policy`` as a batched ``policy(obs (n, *obs_shape), t (n,)) -> actions (n, ...)`` (a :class:`Policy`;
    one already wrapped is returned as it is, its decisions kept)."""
    return policy if isinstance(policy, Policy) else wrap(policy)


def _probe(policy: Policy, obs) -> bool:
    """True when ``policy`` handles a batch: given 2 and then 3 of the real observations ``obs``
    (k, *obs_shape) stacked, it returns 2 and 3 actions of one shape."""
    outs = []
    for n in (2, 3):
        rows = obs[np.arange(n) % len(obs)]
        try:
            out = np.asarray(policy.call(rows, np.zeros(n)))
        except McquadError:
            return False
        if out.ndim == 0 or out.shape[0] != n:
            return False
        outs.append(out)
    return outs[0].shape[1:] == outs[1].shape[1:]
