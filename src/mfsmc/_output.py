"""Output directories that hold only what mfsmc wrote, and files that appear whole or not at all.

mfsmc knows its own outputs by a manifest, ``.mfsmc-manifest.json``, that lists
every file it wrote into a directory. A run stages its files in a hidden
directory inside the target and then, under a lock on the target, moves them
into place, removes the files of its previous run that it does not write again,
and writes the new manifest. So:

- a file mfsmc did not write is never removed or overwritten, whatever the flags;
- a directory holding anything else is refused, unless ``force`` (then mfsmc
  writes beside the other files, still never over them);
- an interrupted or failed run leaves the target as it was; a staging directory
  left by a killed process is removed by the next run into the same target;
- two processes writing the same target do not step on each other: the last
  to finish wins, whole.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no locks, the rest holds
    fcntl = None  # type: ignore[assignment]

from mfsmc._version import __version__

MANIFEST = ".mfsmc-manifest.json"
STAGING_PREFIX = ".mfsmc-staging-"


class OutputError(ValueError):
    """An output directory mfsmc will not write into: the message says why and what to do."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: str | os.PathLike[str], data: str | bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename: readers see the old file or the new one.

    The file gets the ordinary permissions (0666 less the umask), not the
    private ones of a temporary file.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}-")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def publish(tmp: str | os.PathLike[str], path: str | os.PathLike[str]) -> Path:
    """Give the finished temporary file ``tmp`` the ordinary permissions and rename it to ``path``."""
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, path)
    return Path(path)


def owned_files(out: Path) -> set[str]:
    """The files (relative, POSIX) that mfsmc's manifest in ``out`` says it wrote."""
    try:
        doc = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
    except FileNotFoundError:
        return set()
    except (OSError, ValueError):
        raise OutputError(f"{out}: its {MANIFEST} cannot be read; it is not mfsmc's to replace") from None
    files = doc.get("files") if isinstance(doc, dict) else None
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise OutputError(f"{out}: its {MANIFEST} is not one mfsmc wrote")
    return set(files)


def _parent_dirs(files: set[str]) -> set[str]:
    """The folders (relative, POSIX) that hold the given files, at every depth."""
    return {p.as_posix() for f in files for p in Path(f).parents if p != Path(".")}


def foreign_files(out: Path, owned: set[str], limit: int = 3) -> list[str]:
    """Up to ``limit`` entries of ``out`` that mfsmc did not write (staging directories and the manifest aside)."""
    found: list[str] = []
    own_dirs = _parent_dirs(owned)
    for root, dirs, files in os.walk(out):
        rel_root = Path(root).relative_to(out)
        if rel_root == Path("."):
            dirs[:] = [d for d in dirs if not d.startswith(STAGING_PREFIX)]
        for d in list(dirs):
            rel = (rel_root / d).as_posix()
            if rel not in own_dirs:
                found.append(rel + "/")
                dirs.remove(d)
        for f in files:
            rel = (rel_root / f).as_posix()
            if rel not in owned and not (rel_root == Path(".") and f == MANIFEST):
                found.append(rel)
        if len(found) >= limit:
            break
    return sorted(found)[:limit]


def check_output_target(out: Path) -> None:
    """Raise :class:`OutputError` unless ``out`` is, or can be made, a directory (checked before any work)."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out}: is a file, not a directory")
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError(f"--out {out}: {probe} is a file, so {out} cannot be a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"--out {out}: {probe} is not writable")


def preflight(out: str | os.PathLike[str], force: bool = False) -> None:
    """The checks :func:`output_directory` makes on entry, without writing anything: call it before long work."""
    out = Path(out)
    check_output_target(out)
    if out.is_dir() and not force:
        _refuse_foreign(out, owned_files(out))


def _refuse_foreign(out: Path, owned: set[str]) -> None:
    foreign = foreign_files(out, owned)
    if foreign:
        raise OutputError(f"--out {out}: holds files mfsmc did not write ({', '.join(foreign)}); give a new or empty "
                          "directory, or --force to write beside them (none of them is touched)")  # fmt: skip


@contextmanager
def _locked(path: Path, blocking: bool = True) -> Iterator[bool]:
    """Hold an exclusive lock on the directory ``path`` (yields False when ``blocking`` is off and it is held)."""
    if fcntl is None:  # pragma: no cover
        yield True
        return
    fd = os.open(path, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except BlockingIOError:
            yield False
            return
        yield True
    finally:
        os.close(fd)  # releases the lock


def _remove_dead_staging(out: Path) -> None:
    """Remove the staging directories that no living process holds (left by a killed run)."""
    for entry in out.glob(f"{STAGING_PREFIX}*"):
        try:
            with _locked(entry, blocking=False) as free:
                if free:
                    shutil.rmtree(entry, ignore_errors=True)
        except OSError:  # gone meanwhile (its run finished), or not a directory of ours
            continue


def _files_below(root: Path) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file() or p.is_symlink())


def _write_manifest(out: Path, files: set[str]) -> None:
    doc = {"written_by": "mfsmc", "mfsmc_version": __version__, "files": sorted(files)}
    write_atomic(out / MANIFEST, json.dumps(doc, indent=1) + "\n")


@contextmanager
def output_directory(out: str | os.PathLike[str], force: bool = False) -> Iterator[Path]:
    """Yield an empty staging directory; on success its files become ``out``'s mfsmc outputs.

    Checked on entry, before any work is done: ``out`` must be or become a
    writable directory, and hold nothing mfsmc did not write unless ``force``.
    On success, under a lock on ``out``: the staged files replace those of
    mfsmc's previous run, the previous run's files not written again are
    removed, and the manifest is rewritten. A staged file whose name is taken
    by a file mfsmc did not write stops the commit (nothing of the user's is
    ever replaced). On any error or interruption the staging directory is
    removed and ``out`` is as it was (a directory made for the run is removed
    again).

    Raises
    ------
    OutputError
        ``out`` is a file, cannot be created, is not writable, or holds other
        files (without ``force``).
    """
    out = Path(out)
    check_output_target(out)
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"--out {out}: cannot create the directory ({err.strerror or err})") from None
    staging: Path | None = None
    staging_lock = contextlib.ExitStack()
    try:
        with _locked(out):
            _remove_dead_staging(out)
            if not force:
                _refuse_foreign(out, owned_files(out))
            try:
                staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=out))
            except OSError as err:
                raise OutputError(f"--out {out}: cannot write there ({err.strerror or err})") from None
            # Locked while the run lives, from before the lock on out is let go: a later run
            # removes only the staging of a process that is gone.
            staging_lock.enter_context(_locked(staging))
        with staging_lock:
            yield staging
            _commit(out, staging)
            shutil.rmtree(staging, ignore_errors=True)  # while locked: no other run touches it meanwhile
    except BaseException:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
        staging_lock.close()
        if created:
            with contextlib.suppress(OSError):
                out.rmdir()  # only when empty: the run made it and wrote nothing
        raise


def _commit(out: Path, staging: Path) -> None:
    new = set(_files_below(staging))
    with _locked(out):
        old = owned_files(out)
        taken = sorted(f for f in new - old if (out / f).exists() or (out / f).is_symlink())
        if taken:
            raise OutputError(f"--out {out}: would replace {', '.join(taken[:3])}, which mfsmc did not write; "
                              "move it away or give another directory")  # fmt: skip
        _write_manifest(out, old | new)  # first the union: a kill mid-way leaves every file accounted for
        for rel in sorted(new):
            (out / rel).parent.mkdir(parents=True, exist_ok=True)
            publish(staging / rel, out / rel)
        for rel in sorted(old - new):
            with contextlib.suppress(FileNotFoundError):
                (out / rel).unlink()
        for rel in sorted(_parent_dirs(old - new), key=len, reverse=True):
            with contextlib.suppress(OSError):
                (out / rel).rmdir()  # only an emptied directory of mfsmc's
        _write_manifest(out, new)
