"""Output directories: mcquad replaces or deletes only what it wrote itself.

Every directory mcquad writes as an output carries a marker file ``.mcquad``
(JSON ``{"kind": ..., "files": [...]}``) naming what it is:

- ``"trajectory-set"``: a TrajectorySet (``collect``, ``TrajectorySet.save``, ``import-minari``);
- ``"sweep"``: a sweep output (``sweep``, ``reproduce``); ``files`` lists the
  figures and reports written into it, so a replaced run takes them along;
- ``"partial"``: the finished chunks of an unfinished collection (``OUT.partial``).

Ownership is read from the marker alone, never guessed from the files a
directory holds: a directory of a user's that happens to contain a
``run.json``, a ``parts/`` folder or a ``spec.json`` is not mcquad's.  The one
exception is a TrajectorySet written by an mcquad without markers, recognised
only when its ``meta.json`` names the format and every array matches its
checksum (:func:`kind_of`).  Even a marked directory is replaced or deleted
only while it holds nothing but the entries mcquad writes there
(:func:`foreign_entries`): a file a user added to it is never removed, and the
command says which file stopped it.  A directory that is neither empty nor
marked is never replaced or deleted, ``force`` or not; a regular file is never
taken for a directory.  Every path built from a label or a name goes through
:func:`inside`, so nothing lands outside ``--out``.

Locks (:func:`lock`) are files beside the output (``.NAME.mcquad-lock``), held
with ``flock``, holding the line :data:`LOCK_TAG`, and removed when released;
a file of that name with other content is a user's and is left alone.
"""

from __future__ import annotations

import contextlib
import fcntl
import fnmatch
import hashlib
import json
import os
import shutil
import stat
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
    """What mcquad wrote at directory ``path`` (``"trajectory-set"``, ``"sweep"``, ...), or None.

    Read from the marker; without one, only a TrajectorySet whose ``meta.json``
    names the format and whose arrays all match their recorded checksums (as an
    mcquad without markers wrote them) counts as mcquad's.
    """
    p = Path(path)
    if not p.is_dir():
        return None
    info = _read_json(p / MARKER)
    if isinstance(info, dict) and isinstance(info.get("kind"), str):
        return info["kind"]
    return "trajectory-set" if _legacy_set(p) else None


_SET_ARRAYS = ("rewards", "offsets", "seeds")


def _legacy_set(p: Path) -> bool:
    meta = _read_json(p / "meta.json")
    if not (isinstance(meta, dict) and meta.get("format") == "mcquad.TrajectorySet"
            and isinstance(meta.get("sha256"), dict)):
        return False
    for name in _SET_ARRAYS:
        f = p / f"{name}.npy"
        try:
            with open(f, "rb") as fh:
                if hashlib.file_digest(fh, "sha256").hexdigest() != meta["sha256"].get(name):
                    return False
        except OSError:
            return False
    return True


# What mcquad itself writes at the top of each kind of output; anything else there is a user's.
_OWN_ENTRIES = {
    "trajectory-set": (MARKER, "meta.json", "rewards.npy", "offsets.npy", "seeds.npy"),
    "partial": (MARKER, "spec.json", "chunk-*.npz", f"{MARKER}.tmp-*", ".spec.json.tmp-*"),
    "sweep": (MARKER, "run.json", "results.parquet", "manifest.json", "parts", "data",
              f"{MARKER}.tmp-*", ".*.tmp-*"),
}


def foreign_entries(path, kind: str) -> list[str]:
    """The names at the top of mcquad's ``kind`` directory ``path`` that mcquad did not write there.

    Own entries: those of the kind's layout (:data:`_OWN_ENTRIES`) and the files the
    marker records (:func:`record`).  Sorted; empty when mcquad may remove the whole directory.
    """
    p = Path(path)
    own = _OWN_ENTRIES.get(kind, (MARKER,))
    recorded_names = {f.name for f in recorded(p)}
    try:
        names = sorted(os.listdir(p))
    except OSError:
        return []
    return [n for n in names
            if n not in recorded_names and not any(fnmatch.fnmatchcase(n, pat) for pat in own)]


def check_no_foreign(path, kind: str) -> None:
    """Raise :class:`OutputExists` if mcquad's ``kind`` directory ``path`` holds entries mcquad did not write."""
    extra = foreign_entries(path, kind)
    if extra:
        shown = ", ".join(repr(n) for n in extra[:3]) + (f" and {len(extra) - 3} more" if len(extra) > 3 else "")
        raise OutputExists(f"{str(path)!r} is an mcquad {kind} but also holds {shown}, which mcquad did not "
                           "write; it is not replaced or deleted (move those away first)")


def is_empty_dir(path) -> bool:
    p = Path(path)
    return p.is_dir() and not p.is_symlink() and next(p.iterdir(), None) is None


def mark(directory, kind: str, *, keep_files: bool = True) -> None:
    """Write the marker saying that mcquad wrote ``directory`` as ``kind`` (with the files
    recorded so far, unless ``keep_files`` is false)."""
    d = Path(directory)
    info = _read_json(d / MARKER)
    same = isinstance(info, dict) and info.get("kind") == kind
    files = info.get("files", []) if same and keep_files else []
    new = {"kind": kind, "written_by": "mcquad", "files": files}
    if not same or info.get("records_own_files"):  # an older mcquad's marker stays as it was
        new["records_own_files"] = True
    _write_marker(d, new)


def records_own_files(directory) -> bool:
    """True if ``directory``'s marker records every file mcquad writes at its top (markers of this
    mcquad do; an older one's recorded only figures and reports)."""
    info = _read_json(Path(directory) / MARKER)
    return isinstance(info, dict) and info.get("records_own_files") is True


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

    Refused: an empty name, a NUL, the root directory, a regular file (or
    anything but a directory) at ``out`` or at one of its ancestors.  The path
    is normalised lexically (``a/../b`` is ``b``); one without a name of its
    own (``.``, ``..``) is made absolute, so its lock and ``.partial`` sibling
    have a name.  Whether the directory can really be created is found by
    :func:`made_dirs`.
    """
    s = str(out)
    if not s or "\0" in s:
        raise InvalidArgument(f"{what} must be a directory path, got {s!r}")
    p = Path(os.path.normpath(s))  # "new/../out" is "out": no directory "new" made on the way
    if p.name in ("", ".", ".."):
        p = Path(os.path.abspath(p))
    if p.name == "":
        raise InvalidArgument(f"{what} {s!r} is the root directory; give a directory of its own")
    a = p
    while not os.path.lexists(a) and a != a.parent:
        a = a.parent
    if not os.path.isdir(a):
        where = "is" if a == p else f"is below {str(a)!r}, which is"
        raise InvalidArgument(f"{what} {s!r} {where} a file, not a directory")
    return p


def refuse_link(path) -> None:
    """Raise :class:`OutputExists` if output ``path`` is a symbolic link: the link is the user's, whatever it
    points to, so mcquad neither replaces it nor writes through it."""
    if os.path.islink(path):
        raise OutputExists(f"output {str(path)!r} is a symbolic link (to {os.readlink(path)!r}); mcquad writes "
                           "only into directories, never over or through a link (give the directory itself)")


def check_owned(path, kind: str) -> None:
    """Raise :class:`OutputExists` unless ``path`` is absent, an empty directory, or marked mcquad's ``kind``
    (and :class:`InvalidArgument` if it is below a file, see :func:`check_target`)."""
    p = check_target(path)
    refuse_link(p)
    if not os.path.lexists(p) or is_empty_dir(p) or kind_of(p) == kind:
        return
    kind_found = kind_of(p)
    found = ("a file" if not p.is_dir() else f"an mcquad {kind_found}" if kind_found
             else "files mcquad did not write (no .mcquad marker)")
    raise OutputExists(f"output {str(p)!r} holds {found}; mcquad replaces only its own {kind} directories "
                       "(choose another path, or move it away)")


def check_replaceable(path, kind: str) -> None:
    """Raise :class:`OutputExists` unless mcquad may replace or delete ``path`` as its ``kind``: absent,
    empty, or marked ``kind`` and holding only what mcquad writes there (:func:`check_no_foreign`)."""
    check_owned(path, kind)
    p = Path(path)
    if p.is_dir() and not p.is_symlink() and not is_empty_dir(p):
        check_no_foreign(p, kind)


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


def remove_own(path, kind: str, *, keep_foreign: bool = False) -> None:
    """Delete directory ``path`` if mcquad wrote it as ``kind``; raise :class:`OutputExists` otherwise.

    With ``keep_foreign``, a marked directory that also holds entries mcquad did
    not write loses only mcquad's own files (and the directory, once empty);
    the others stay where they are.
    """
    p = Path(path)
    if not os.path.lexists(p):
        return
    if not keep_foreign:
        check_replaceable(p, kind)  # marked kind, and nothing in it that mcquad did not write
        shutil.rmtree(p)
        return
    check_owned(p, kind)
    foreign = set(foreign_entries(p, kind))
    for name in os.listdir(p):
        if name not in foreign and name != MARKER:
            q = p / name
            shutil.rmtree(q) if q.is_dir() and not q.is_symlink() else q.unlink()
    if not foreign:
        (p / MARKER).unlink(missing_ok=True)
        p.rmdir()


def lock_path(out) -> Path:
    """The lock file of output ``out``: ``.NAME.mcquad-lock`` beside it."""
    p = check_target(out)
    p = Path(os.path.abspath(p))
    return p.with_name(f".{p.name}.mcquad-lock")


LOCK_TAG = b"mcquad lock\n"  # what a lock file holds: a file of its name holding anything else is a user's


@contextlib.contextmanager
def lock(out, *, wait: bool):
    """Hold the exclusive lock of output ``out`` (waiting for it if ``wait``, else OutputExists).

    The lock file is removed on release.  A waiter that then finds the path
    gone or replaced takes the lock again on the current file, so two holders
    never coexist.  A file at the lock's path that holds anything but
    :data:`LOCK_TAG` (or nothing, as just created) is not mcquad's: it is
    neither written nor removed, and the command stops with :class:`OutputExists`.
    """
    path = lock_path(out)
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        except OSError as e:
            raise OutputExists(f"cannot use the lock file {str(path)!r} of output {str(out)!r}: "
                               f"{e.strerror or e}") from None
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
            content = os.pread(fd, len(LOCK_TAG) + 1, 0)
            if content not in (b"", LOCK_TAG) or not stat.S_ISREG(os.fstat(fd).st_mode):
                os.close(fd)
                raise OutputExists(f"{str(path)!r}, the lock file of output {str(out)!r}, holds data "
                                   "mcquad did not write; it is left alone (move it away)")
            if not content:
                os.pwrite(fd, LOCK_TAG, 0)
            break
        os.close(fd)
    try:
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        os.close(fd)

