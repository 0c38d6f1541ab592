"""Output directories: mcquad replaces or deletes only what it wrote itself.

Every directory mcquad writes as an output carries a marker file ``.mcquad``
(JSON ``{"kind": ..., "files": [...]}``) naming what it is:

- ``"trajectory-set"``: a TrajectorySet (``collect``, ``TrajectorySet.save``, ``import-minari``);
- ``"sweep"``: a sweep output (``sweep``, ``reproduce``); ``files`` lists the
  figures and reports written into it, so a replaced run takes them along;
- ``"partial"``: the finished chunks of an unfinished collection (``OUT.partial``).

Directories written by an mcquad without markers are recognised by their own
files (a TrajectorySet's ``meta.json``, a sweep's ``run.json``).  A directory
that is neither empty nor marked is never replaced or deleted, ``force`` or
not; a regular file is never taken for a directory.  Every path built from a
label or a name goes through :func:`inside`, so nothing lands outside ``--out``.

Locks (:func:`lock`) are files beside the output (``.NAME.mcquad-lock``), held
with ``flock`` and removed when released.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import uuid
from pathlib import Path

from .errors import InvalidArgument, OutputExists

MARKER = ".mcquad"
_NAME_MAX = 255  # bytes per path component on the usual filesystems


def inside(out, *parts) -> Path:
    """``out / part / ...``, refusing any part that could lead outside ``out``.

    Each part (a label, a name, a file name; it may hold ``/``) must be a
    non-empty string whose components are neither ``.`` nor ``..``, hold no NUL
    and fit a file name (255 bytes).  Raises :class:`InvalidArgument` naming
    the part otherwise.
    """
    for part in parts:
        if not isinstance(part, str):
            raise InvalidArgument(f"a path name must be a string, got {part!r}")
        comps = part.split("/")
        if (not part or part.startswith("/") or "\0" in part
                or any(c in ("", ".", "..") or len(c.encode("utf-8", "surrogateescape")) > _NAME_MAX
                       for c in comps)):
            raise InvalidArgument(f"{part!r} cannot be a file name inside the output directory {str(out)!r} "
                                  "(empty, '.', '..', absolute, NUL or over 255 bytes)")
    return Path(out).joinpath(*parts)


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None


def kind_of(path) -> str | None:
    """What mcquad wrote at directory ``path`` (``"trajectory-set"``, ``"sweep"``, ...), or None."""
    p = Path(path)
    if not p.is_dir():
        return None
    info = _read_json(p / MARKER)
    if isinstance(info, dict) and isinstance(info.get("kind"), str):
        return info["kind"]
    meta = _read_json(p / "meta.json")  # written by an mcquad without markers
    if isinstance(meta, dict) and meta.get("format") == "mcquad.TrajectorySet":
        return "trajectory-set"
    if (p / "run.json").is_file():
        return "sweep"
    if p.name.endswith(".partial") and (p / "spec.json").is_file():
        return "partial"
    return None


def is_empty_dir(path) -> bool:
    p = Path(path)
    return p.is_dir() and not p.is_symlink() and next(p.iterdir(), None) is None


def mark(directory, kind: str, *, keep_files: bool = True) -> None:
    """Write the marker saying that mcquad wrote ``directory`` as ``kind`` (with the files
    recorded so far, unless ``keep_files`` is false)."""
    d = Path(directory)
    info = _read_json(d / MARKER)
    same = keep_files and isinstance(info, dict) and info.get("kind") == kind
    files = info.get("files", []) if same else []
    _write_marker(d, {"kind": kind, "written_by": "mcquad", "files": files})


def _write_marker(d: Path, info: dict) -> None:
    tmp = d / f"{MARKER}.tmp-{uuid.uuid4().hex[:8]}"
    tmp.write_text(json.dumps(info, indent=2))
    os.replace(tmp, d / MARKER)


def record(directory, *paths) -> None:
    """Add files mcquad wrote into its output ``directory`` to the marker (to remove them with the run)."""
    d = Path(directory)
    info = _read_json(d / MARKER)
    if not isinstance(info, dict):
        return
    names = set(info.get("files", []))
    for p in paths:
        p = Path(p)
        if p.parent.resolve() == d.resolve():
            names.add(p.name)
    _write_marker(d, {**info, "files": sorted(names)})


def recorded(directory) -> list[Path]:
    """The files recorded in ``directory``'s marker (see :func:`record`)."""
    info = _read_json(Path(directory) / MARKER)
    names = info.get("files", []) if isinstance(info, dict) else []
    return [Path(directory) / n for n in names
            if isinstance(n, str) and "/" not in n and n not in ("", ".", "..")]


def check_target(out, what: str = "output") -> Path:
    """``out`` as a Path if a directory can be written there; else :class:`InvalidArgument`.

    Refused: an empty name, a NUL, a regular file (or anything but a
    directory) at ``out`` or at one of its ancestors.  The path is normalised
    lexically (``a/../b`` is ``b``).  Whether the directory
    can really be created is found by :func:`made_dirs`.
    """
    s = str(out)
    if not s or "\0" in s:
        raise InvalidArgument(f"{what} must be a directory path, got {s!r}")
    p = Path(os.path.normpath(s))  # "new/../out" is "out": no directory "new" made on the way
    a = p
    while not os.path.lexists(a) and a != a.parent:
        a = a.parent
    if not os.path.isdir(a):
        where = "is" if a == p else f"is below {str(a)!r}, which is"
        raise InvalidArgument(f"{what} {s!r} {where} a file, not a directory")
    return p


def check_replaceable(path, kind: str) -> None:
    """Raise :class:`OutputExists` unless ``path`` is absent, an empty directory, or mcquad's own ``kind``
    (and :class:`InvalidArgument` if it is below a file, see :func:`check_target`)."""
    p = check_target(path)
    if not os.path.lexists(p) or is_empty_dir(p) or kind_of(p) == kind:
        return
    kind_found = kind_of(p)
    found = ("a file" if not p.is_dir() else f"an mcquad {kind_found}" if kind_found
             else "files mcquad did not write")
    raise OutputExists(f"output {str(p)!r} holds {found}; mcquad replaces only its own {kind} directories "
                       "(choose another path, or move it away)")


@contextlib.contextmanager
def made_dirs(path, what: str = "output"):
    """Create directory ``path`` with its parents; if the block raises, remove those created here.

    Only directories this call created, and only while empty, are removed, so a
    failed command leaves the filesystem as it found it.  An ``OSError`` while
    creating (``/proc``, a read-only or full disk, permissions) is an
    :class:`InvalidArgument` naming ``path``.
    """
    p = Path(path)
    created = []
    a = p
    while not os.path.lexists(a) and a != a.parent:
        created.append(a)
        a = a.parent
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        _remove_empty(created)
        raise InvalidArgument(f"cannot create the {what} directory {str(p)!r}: {e.strerror or e}") from None
    try:
        yield p
    except BaseException:
        _remove_empty(created)
        raise


def _remove_empty(dirs) -> None:
    for d in dirs:  # deepest first
        try:
            d.rmdir()
        except OSError:
            return


def remove_own(path, kind: str) -> None:
    """Delete directory ``path`` if mcquad wrote it as ``kind``; raise :class:`OutputExists` otherwise."""
    p = Path(path)
    if not os.path.lexists(p):
        return
    check_replaceable(p, kind)
    shutil.rmtree(p)


def lock_path(out) -> Path:
    """The lock file of output ``out``: ``.NAME.mcquad-lock`` beside it."""
    p = Path(os.path.abspath(out))
    return p.with_name(f".{p.name}.mcquad-lock")


@contextlib.contextmanager
def lock(out, *, wait: bool):
    """Hold the exclusive lock of output ``out`` (waiting for it if ``wait``, else OutputExists).

    The lock file is removed on release.  A waiter that then finds the path
    gone or replaced takes the lock again on the current file, so two holders
    never coexist.
    """
    path = lock_path(out)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            os.close(fd)
            raise OutputExists(f"output {str(out)!r} is being written by another mcquad process") from None
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        os.close(fd)
