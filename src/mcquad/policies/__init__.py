"""Policies: NumPy callables ``policy(obs, t=None) -> actions``.

``obs`` is ``(batch, obs_dim)``; ``t`` is ``(batch,)`` simulated time in seconds
of each row (time-invariant policies ignore it; a policy that needs it raises
:class:`~mcquad.errors.InvalidArgument` without it).  Actions are
``(batch,)`` ints for discrete envs or ``(batch, act_dim)`` floats.

Shipped policies are loaded by name with :func:`load`, which also takes the specs of
:mod:`.loaders`: ``module:attr``, ``path/to/file.py:attr``, ``sb3:model.zip``, ``onnx:policy.onnx``.
Trained DAU weights ship as small ``.npz`` files in ``mcquad/policies/weights``
and load without torch.
"""

from __future__ import annotations

from importlib import import_module
from pathlib import Path

from ..errors import InvalidArgument

WEIGHTS_DIR = Path(__file__).parent / "weights"

# name -> "module:factory"; the factory takes no arguments and returns the policy.  Every module
# named here is in this package (tests/test_layering.py checks: a string import is an import).
_BUILTIN = {
    "cartpole/drop": "mcquad.policies.classic:cartpole_drop",
    "cartpole/balance": "mcquad.policies.classic:cartpole_balance",
    "mountaincar/energy": "mcquad.policies.classic:mountaincar_energy",
    "linear/zero": "mcquad.policies.classic:linear_zero",  # LinearQuadratic-v0: offset 0, u = -k x
}


def available() -> list[str]:
    """Names accepted by :func:`load`."""
    dau = sorted(f"dau/{p.stem}" for p in WEIGHTS_DIR.glob("*.npz"))
    return sorted(_BUILTIN) + dau


def load(name: str, *, deterministic: bool = True):
    """The shipped policy called ``name`` (e.g. ``"cartpole/drop"``, ``"dau/Hopper"``), or the one a
    :mod:`.loaders` spec names (``"mypkg.mod:policy"``, ``"sb3:model.zip"``, ...); ``deterministic``
    applies to ``sb3:`` models."""
    if not isinstance(name, str):
        raise InvalidArgument(f"policy name must be a string, got {type(name).__name__}")
    from .loaders import is_spec, load_policy_spec

    if is_spec(name):
        return load_policy_spec(name, deterministic=deterministic)
    if name in _BUILTIN:
        module, factory = _BUILTIN[name].split(":")
        return getattr(import_module(module), factory)()
    if name.startswith("dau/") and (WEIGHTS_DIR / f"{name[4:]}.npz").is_file():
        from .mlp import load_npz

        return load_npz(WEIGHTS_DIR / f"{name[4:]}.npz", name=name)
    raise InvalidArgument(f"unknown policy {name!r}; available: {', '.join(available())}, "
                          "or module:attr, file.py:attr, sb3:model.zip, onnx:policy.onnx")


def _policy_file(name: str):
    """The file whose bytes define policy ``name``, or None (mcquad's own code-only policies)."""
    from pathlib import Path

    if name.startswith("dau/"):
        return WEIGHTS_DIR / f"{name[4:]}.npz"
    kind, _, rest = name.partition(":")
    if not rest:
        return None
    if kind in ("sb3", "onnx"):
        return Path(rest)
    where = name.rpartition(":")[0]
    if where.endswith(".py"):
        return Path(where)
    import importlib.util

    try:  # module:attr: the module's source file, found without importing it
        spec = importlib.util.find_spec(where)
    except (ImportError, ValueError):
        return None
    return Path(spec.origin) if spec is not None and spec.origin and spec.has_location else None


def fingerprint(name: str) -> str | None:
    """A digest of the file behind policy ``name``: shipped weights (``dau/...``), a model file
    (``sb3:``, ``onnx:``) or the Python file of ``file.py:attr`` / ``module:attr``; None for
    mcquad's code-only policies or a file that cannot be read.

    Collections are cached by spec; the digest makes a retrained or edited policy a new spec.
    (For ``module:attr`` only the module's own file counts, not what it imports.)
    """
    if not isinstance(name, str):
        return None
    f = _policy_file(name)
    if f is None or not f.is_file():
        return None
    import hashlib

    return hashlib.sha256(f.read_bytes()).hexdigest()[:16]


def resolve(policy):
    """A policy callable from a name or a callable (an SB3 model or a torch module is wrapped as
    :func:`.loaders.wrap` does)."""
    if isinstance(policy, str):
        return load(policy)
    from .loaders import _is_sb3, _is_torch_module, wrap

    return wrap(policy) if _is_sb3(policy) or _is_torch_module(policy) else policy
