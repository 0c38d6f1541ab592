"""Provenance: which code produced a result (package versions live in :mod:`mcquad.trajectories`)."""

from __future__ import annotations

import subprocess
import tomllib
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        p = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return p.stdout.strip() if p.returncode == 0 else None


def source_root(package_dir: Path = PACKAGE_DIR) -> Path | None:
    """The git checkout of mcquad itself that holds ``package_dir``, or None.

    Only a checkout whose ``pyproject.toml`` names the project ``mcquad`` and
    whose ``src/mcquad`` is ``package_dir`` counts: an installed package that
    merely sits inside some other repository (a virtualenv in a user's project,
    say) has no revision of its own.
    """
    top = _git(["rev-parse", "--show-toplevel"], package_dir)
    if not top:
        return None
    root = Path(top)
    try:
        name = tomllib.loads((root / "pyproject.toml").read_text())["project"]["name"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if name != "mcquad" or (root / "src" / "mcquad").resolve() != package_dir.resolve():
        return None
    return root


def git_revision(package_dir: Path = PACKAGE_DIR) -> str | None:
    """The git revision of the mcquad checkout the package is imported from, ``+dirty`` when
    tracked files of the package differ from it; None when it is not such a checkout."""
    root = source_root(package_dir)
    if root is None:
        return None
    rev = _git(["rev-parse", "HEAD"], root)
    if not rev:
        return None
    dirty = _git(["status", "--porcelain", "--untracked-files=no", "--", str(package_dir)], root)
    return rev + ("+dirty" if dirty else "")
