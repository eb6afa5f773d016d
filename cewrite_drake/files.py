"""The output contract: the one implementation of how every ``cewrite`` command writes.

* **Files** (:func:`atomic_open`): written to a temporary name beside the target and renamed
  over it, so a crash never leaves half a file; an existing target that is not a regular file
  (a folder, a device such as ``/dev/full``, a FIFO) and a target that is also an input are refused.
* **Folders** (:func:`staged_output_dir`): ``--out`` is never empty, the root, the home folder,
  the working folder or one of its parents, nor a folder holding an input. An existing folder is
  replaced only if it is empty, or with ``force``, or if every file in it is one cewrite wrote
  there: its :data:`MARKER` file holds a manifest (every file's path, size and SHA-256) and the
  folder holds nothing else and nothing changed. A sweep's folder (:data:`MARKER` of kind
  ``sweep``) is never replaced by another command, not even with ``force``. The new content is
  staged beside it and swapped in with one atomic rename (Linux ``renameat2(RENAME_EXCHANGE)``;
  elsewhere two renames), the old one removed after, with SIGINT and SIGTERM held back during
  the swap: an interrupt at any instant leaves the complete old or the complete new output. A
  symlink given as ``--out`` keeps pointing at the folder it names, which gets the new content.
* **Locks** (:func:`output_lock`): a writer holds a lock on its ``--out`` (``flock`` on a file
  beside it) from its checks to its last rename; a second writer on the same ``--out`` is
  refused with one line naming the first's process. The kernel drops the lock of a killed
  process, so a lock file a SIGKILL left behind is stale and taken over; the holder of the lock
  also removes what a killed writer staged beside the folder.
* **File sets** (:func:`staged_files`): a set of files written into an existing folder (the
  figures of ``cewrite report``) is staged and renamed in together, signals held back.

Only the standard library; every failure is a one-line :class:`~cewrite_drake.errors.UserError`.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import hashlib
import json
import os
import shutil
import signal
import socket
import stat
import tempfile
import threading
import time
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None

from .errors import UserError

#: The file every output folder holds: its manifest, what makes it replaceable by the next run.
MARKER = ".cewrite-output"
#: The manifest's format version (``MARKER`` holds JSON ``{"cewrite_output": 1, "kind", "files"}``).
MANIFEST_VERSION = 1
#: Names of what a writer puts beside its target (``.<name>`` + one of these + random letters):
#: its lock, its staged folder, the old content during a swap, a file being written.
LOCK_SUFFIX, STAGE_TAG, OLD_TAG, TMP_SUFFIX = ".cewrite-lock", ".cewrite-stage.", ".cewrite-old.", ".cewrite-tmp"
#: How much of a user's value an error message quotes [characters].
QUOTE_LIMIT = 200

# mkstemp creates files readable by their owner only; results get the usual umask-based mode.
_UMASK = os.umask(0)
os.umask(_UMASK)
FILE_MODE = 0o666 & ~_UMASK
DIR_MODE = 0o777 & ~_UMASK

_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def quote(value, limit: int = QUOTE_LIMIT) -> str:
    """``str(value)`` on one line (newlines escaped) and cut to about ``limit`` characters: a
    user's value in an error message."""
    text = str(value).replace("\r", "\\r").replace("\n", "\\n")
    return text if len(text) <= limit else f"{text[: limit - 30]}... ({len(text)} characters)"


def _os_error(what: str, e: OSError) -> UserError:
    where = f" ({quote(e.filename)})" if e.filename else ""
    return UserError(f"{what}: {e.strerror or e}{where}")


# ----------------------------------------------------------------------------- signals


@contextlib.contextmanager
def signals_deferred():
    """Hold SIGINT and SIGTERM back for the block (a few renames): a signal that arrives is
    delivered as ``KeyboardInterrupt`` right after it. A no-op outside the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = {s: signal.signal(s, lambda number, frame: caught.append(number)) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if caught:
            handler = previous[caught[0]]
            if callable(handler):
                handler(caught[0], None)  # as it would have run (the CLI's raises KeyboardInterrupt)
            elif handler == signal.SIG_DFL and caught[0] == signal.SIGINT:
                raise KeyboardInterrupt
            elif handler == signal.SIG_DFL:
                signal.raise_signal(caught[0])


# ----------------------------------------------------------------------------- files


def check_not_input(path, inputs, *, what: str = "--out") -> None:
    """Raise :class:`UserError` if ``path`` is (the same file as) one of ``inputs``."""
    real = os.path.realpath(path)
    for source in inputs:
        if source is None or str(source) == "":
            continue
        if os.path.realpath(source) == real or (os.path.exists(path) and os.path.exists(source)
                                                 and os.path.samefile(path, source)):
            raise UserError(f"{what} {quote(path)} is also an input ({quote(source)}); give another file")


@contextlib.contextmanager
def atomic_open(path, mode: str = "wb", *, replace: bool = True):
    """Open a temporary file beside ``path`` for writing; rename it to ``path`` on success.

    On any exception (and on SIGINT/SIGTERM in the CLI) the temporary file is removed and
    ``path`` keeps its old content. A folder that cannot be created or written, an empty path,
    or a ``path`` that exists and is not a regular file is a :class:`UserError`. With
    ``replace=False`` an existing ``path`` is never replaced, not even one that appears while the
    file is written: the complete file gets its name by a hard link, which fails if the name is
    taken (:class:`UserError`; where the file system has no hard links, a check then a rename).
    """
    if str(path).strip() == "":
        raise UserError("the output file name is empty")
    path = Path(path)
    if path.exists() and not stat.S_ISREG(os.stat(path).st_mode):
        kind = "a folder" if path.is_dir() else "not a regular file"
        raise UserError(f"cannot write {quote(path)}: it is {kind}")
    if path.is_symlink():  # write through the link: the link stays, its target gets the content
        path = Path(os.path.realpath(path))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name[:100]}.", suffix=TMP_SUFFIX, dir=path.parent)
    except OSError as e:  # e.g. a parent is a file, or no permission
        raise _os_error(f"cannot write {quote(path)}", e) from None
    try:
        with os.fdopen(fd, mode) as f:
            yield f
        os.chmod(tmp, FILE_MODE)
        try:
            if replace:
                os.replace(tmp, path)
            else:
                _rename_new(tmp, path)
        except OSError as e:
            raise _os_error(f"cannot write {quote(path)}", e) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _rename_new(tmp: str, path: Path) -> None:
    """Give the complete file ``tmp`` the name ``path`` only if nothing has that name yet."""
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise UserError(f"cannot write {quote(path)}: a file of that name exists (it appeared while this command "
                        "ran); move it away, or give --force to replace it") from None
    except OSError as e:
        if e.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.ENOSYS, errno.EMLINK):
            raise
        if os.path.lexists(path):  # no hard links here (e.g. FAT, some network file systems)
            raise UserError(f"cannot write {quote(path)}: a file of that name exists; move it away, or give --force "
                            "to replace it") from None
        os.replace(tmp, path)
        return
    os.unlink(tmp)


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    with atomic_open(path, "w") as f:
        f.write(text)
    return Path(path)


# ----------------------------------------------------------------------------- folders


def _is_within(inner: Path, outer: Path) -> bool:
    return inner == outer or outer in inner.parents


def check_output_folder(out_dir, *, inputs=(), force: bool = False, what: str = "--out",
                        sweep: bool = False) -> Path:
    """The real folder that ``out_dir`` names, if a command may replace it; else :class:`UserError`.

    Refused: an empty name, the root, the home folder or a parent of it, the working folder or
    a parent of it, a folder that holds (or is) one of ``inputs``, an existing file, a broken
    symlink, an existing non-empty folder whose :data:`MARKER` manifest does not vouch for every
    file in it unless ``force`` (:func:`check_replaceable`), and a sweep's folder (unless ``sweep``).
    """
    if str(out_dir).strip() == "":
        raise UserError(f"{what} is empty: give a folder name, e.g. runs/out")
    given = Path(out_dir)
    if given.is_symlink() and not given.exists():
        raise UserError(f"{what} {quote(out_dir)} is a symlink to a missing folder ({quote(os.readlink(given))})")
    real = Path(os.path.realpath(given))
    cwd = Path(os.path.realpath(Path.cwd()))
    try:
        home = Path(os.path.realpath(Path.home()))
    except (RuntimeError, KeyError):  # no HOME and no passwd entry: nothing to protect there
        home = None
    if real == Path(real.anchor):
        raise UserError(f"{what} {quote(out_dir)} is the root folder; give a folder of its own, e.g. runs/out")
    if home is not None and _is_within(home, real):
        raise UserError(f"{what} {quote(out_dir)} is your home folder or holds it; give a folder of its own")
    if _is_within(cwd, real):
        raise UserError(f"{what} {quote(out_dir)} is the working folder or holds it; give a folder of its own, "
                        "e.g. runs/out")
    for source in inputs:
        if source is None or str(source) == "":
            continue
        if _is_within(Path(os.path.realpath(source)), real):
            raise UserError(f"{what} {quote(out_dir)} is or holds the input {quote(source)}; give another folder")
    if real.exists() or real.is_symlink():
        if not real.is_dir():
            raise UserError(f"output folder {quote(out_dir)} is an existing file")
        check_replaceable(real, out_dir, force=force, what=what, sweep=sweep)
    return real


def read_manifest(folder) -> dict | None:
    """The manifest in ``folder``'s :data:`MARKER` (``{"kind", "files": {path: {"size", "sha256"}}}``),
    or None if it has none, or one that is not a manifest (an older cewrite's plain marker)."""
    try:
        data = json.loads((Path(folder) / MARKER).read_text())
    except (OSError, ValueError):
        return None
    if not (isinstance(data, dict) and data.get("cewrite_output") == MANIFEST_VERSION
            and isinstance(data.get("files"), dict) and isinstance(data.get("kind"), str)):
        return None
    return data


def file_digest(path) -> str:
    """SHA-256 (hex) of the file at ``path``."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def folder_manifest(folder) -> dict[str, dict]:
    """Relative path -> ``{"size", "sha256"}`` of every file under ``folder`` but its :data:`MARKER`
    (symlinks are recorded as files of their link text)."""
    folder = Path(folder)
    out = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        dirnames.sort()
        for name in sorted(filenames) + [d for d in dirnames if os.path.islink(os.path.join(dirpath, d))]:
            p = Path(dirpath) / name
            rel = p.relative_to(folder).as_posix()
            if rel == MARKER:
                continue
            if p.is_symlink():
                link = os.readlink(p).encode()
                out[rel] = {"size": len(link), "sha256": hashlib.sha256(link).hexdigest(), "link": True}
            else:
                out[rel] = {"size": p.stat().st_size, "sha256": file_digest(p)}
    return out


def foreign_entries(folder, manifest: dict) -> list[str]:
    """What in ``folder`` its ``manifest`` does not vouch for: a file or link not listed or changed
    since (size, then SHA-256), a folder holding no listed file ("name/")."""
    folder = Path(folder)
    listed = manifest["files"]
    parents = {str(Path(rel).parent.as_posix()) for rel in listed}
    parents = {p for rel in parents for p in [rel, *[q.as_posix() for q in Path(rel).parents]]}
    out = []
    for dirpath, dirnames, filenames in os.walk(folder):
        dirnames.sort()
        here = Path(dirpath)
        for name in sorted(dirnames):
            rel = (here / name).relative_to(folder).as_posix()
            if os.path.islink(here / name):
                filenames.append(name)
            elif rel not in parents:
                out.append(rel + "/")
        dirnames[:] = [d for d in dirnames if not os.path.islink(here / d) and (here / d).relative_to(folder).as_posix() in parents]
        for name in sorted(filenames):
            p = here / name
            rel = p.relative_to(folder).as_posix()
            if rel == MARKER:
                continue
            entry = listed.get(rel)
            if not isinstance(entry, dict):
                out.append(rel)
            elif p.is_symlink():
                link = os.readlink(p).encode()
                if not entry.get("link") or hashlib.sha256(link).hexdigest() != entry.get("sha256"):
                    out.append(rel)
            elif entry.get("link") or p.stat().st_size != entry.get("size") or file_digest(p) != entry.get("sha256"):
                out.append(rel)
    return out


def check_replaceable(real: Path, given, *, force: bool = False, what: str = "--out", sweep: bool = False) -> None:
    """Raise :class:`UserError` unless the existing folder ``real`` may be replaced (module doc):
    empty, or every entry vouched for by its manifest, or ``force``; a sweep's folder never
    (unless the caller is the sweep, ``sweep``, which checks its folder itself)."""
    manifest = read_manifest(real)
    if _is_sweep_folder(real, manifest) and not sweep:
        raise UserError(f"{what} {quote(given)} is a sweep's folder (its results.csv and runs/): no other command "
                        "replaces it, not even with --force; give another folder")
    if force or not any(real.iterdir()):
        return
    if not (real / MARKER).exists():
        raise UserError(f"{what} {quote(given)} exists and is not a cewrite output (it has no {MARKER}); "
                        "give a new folder, or --force to replace it")
    if manifest is None:
        raise UserError(f"{what} {quote(given)}: its {MARKER} holds no manifest of the files cewrite wrote there "
                        "(an older cewrite's output?); give a new folder, or --force to replace it")
    foreign = foreign_entries(real, manifest)
    if foreign:
        names = ", ".join(quote(n, 80) for n in foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
        raise UserError(f"{what} {quote(given)} holds files cewrite did not write there or that changed since "
                        f"({names}); move them out, give a new folder, or --force to replace it")


def marker_text(kind: str, files: dict | None = None) -> str:
    """The :data:`MARKER` text of a folder of ``kind`` whose manifest is ``files`` (none: a
    sweep's, which is never replaced and grows as results arrive)."""
    return json.dumps({"cewrite_output": MANIFEST_VERSION, "kind": kind, "files": files or {}}, indent=1,
                      sort_keys=True) + "\n"


def _is_sweep_folder(folder: Path, manifest: dict | None) -> bool:
    """A sweep's folder: its manifest says so, or an older cewrite's marker did ("cewrite sweep")."""
    if manifest is not None:
        return manifest["kind"] == "sweep"
    try:
        with open(folder / MARKER, "rb") as f:
            return f.read(64).startswith(b"cewrite sweep")
    except OSError:
        return False


def write_manifest(folder, kind: str) -> Path:
    """Write ``folder``'s :data:`MARKER`: the manifest of every file in it (:func:`folder_manifest`)."""
    path = Path(folder) / MARKER
    path.write_text(marker_text(kind, folder_manifest(folder)))
    return path


# ----------------------------------------------------------------------------- locks


def _lock_path(target: Path) -> Path:
    return target.parent / f".{target.name[:100]}{LOCK_SUFFIX}"


@contextlib.contextmanager
def output_lock(target, *, what: str = "--out", shown=None):
    """Hold the lock of the output ``target`` (a folder or file path) for the block (module doc).

    Raises :class:`UserError` naming the holder if another process holds it. Once held, the
    leftovers of a killed writer beside ``target`` (its staged folder, its old content) are
    removed: no writer can be using them. A no-op where ``fcntl`` is missing (not POSIX)."""
    target = Path(target)
    if fcntl is None:  # pragma: no cover - not POSIX
        yield
        return
    path = _lock_path(target)
    # The folders made here for the lock (deepest first) go again if the block leaves them empty:
    # a refused run leaves no empty parent of its --out.
    made = [p for p in (target.parent, *target.parent.parents) if not p.exists()]
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise _os_error(f"cannot create the output folder {quote(shown or target)}", e) from None
    for _ in range(100):
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, FILE_MODE)
        except OSError as e:
            raise _os_error(f"cannot lock {quote(shown or target)}", e) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = _read_holder(fd)
            os.close(fd)
            raise UserError(f"{what} {quote(shown or target)} is being written by another cewrite ({holder}); "
                            "wait for it to finish, or give another folder") from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except OSError:
            same = False
        if same:
            break
        os.close(fd)  # the file was removed by its last holder after we opened it: again
    else:  # pragma: no cover - a hundred removals in a row
        raise UserError(f"cannot lock {quote(shown or target)}: its lock file keeps changing")
    try:
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}).encode())
        remove_leftovers(target)
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)
        os.close(fd)
        for folder in made:
            try:
                folder.rmdir()  # only if empty (the output is in it after a success)
            except OSError:
                break


def _read_holder(fd) -> str:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        info = json.loads(os.read(fd, 4096).decode() or "{}")
        started = time.strftime("%H:%M:%S", time.localtime(float(info["started"])))
        return f"process {int(info['pid'])} on {quote(info['host'], 60)}, since {started}"
    except (OSError, ValueError, KeyError, TypeError):
        return "a process that has just started"


def remove_leftovers(target: Path) -> list[Path]:
    """Remove what a killed writer of ``target`` left beside it (its staged folder, the old content
    of a swap, a half-written file): call with ``target``'s lock held. Returns what was removed."""
    head = f".{target.name[:100]}"
    removed = []
    try:
        entries = list(os.scandir(target.parent))
    except OSError:
        return removed
    for entry in entries:
        name = entry.name
        if not name.startswith(head):
            continue
        rest = name[len(head):]
        if rest.startswith((STAGE_TAG, OLD_TAG)) and entry.is_dir(follow_symlinks=False):
            shutil.rmtree(entry.path, ignore_errors=True)
        elif rest.startswith(".") and rest.endswith(TMP_SUFFIX) and entry.is_file(follow_symlinks=False):
            with contextlib.suppress(OSError):
                os.unlink(entry.path)
        else:
            continue
        removed.append(Path(entry.path))
    return removed


def remove_temporaries(folder) -> int:
    """Remove the half-written files (``*``:data:`TMP_SUFFIX`) a killed writer left anywhere under
    ``folder`` (a sweep's, resumed: call with its lock held). Returns how many."""
    n = 0
    for p in Path(folder).rglob(f".*{TMP_SUFFIX}"):
        if p.is_file() and not p.is_symlink():
            with contextlib.suppress(OSError):
                p.unlink()
                n += 1
    return n


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one atomic step (Linux ``renameat2(RENAME_EXCHANGE)``); False where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(b))


def replace_folder(new: Path, target: Path) -> None:
    """Put the complete folder ``new`` at ``target`` (replacing a folder there), atomically at
    every instant; the old content is removed after. Call with signals deferred."""
    if not target.exists():
        os.rename(new, target)
        return
    if _exchange(new, target):
        shutil.rmtree(new, ignore_errors=True)  # ``new`` now holds the old content
        return
    old = Path(tempfile.mkdtemp(prefix=f".{target.name[:100]}{OLD_TAG}", dir=target.parent))
    os.rename(target, old / "content")
    try:
        os.rename(new, target)
    except BaseException:
        os.rename(old / "content", target)  # put the old one back
        raise
    finally:
        shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def staged_output_dir(out_dir, *, inputs=(), force: bool = False, kind: str = "run"):
    """Write an output folder all at once (see the module doc): yields a temporary folder beside
    ``out_dir``, with ``out_dir``'s lock held (:func:`output_lock`) and ``out_dir`` checked under
    it with :func:`check_output_folder`.

    On success the staged folder gets its manifest (:data:`MARKER`, of ``kind``) and replaces
    ``out_dir``; on any error or interrupt it is removed and ``out_dir`` is left as it was.
    """
    target = check_output_folder(out_dir, inputs=inputs, force=force)  # first: a refused --out takes no lock
    with output_lock(target, shown=out_dir):
        target = check_output_folder(out_dir, inputs=inputs, force=force)  # again, now that no one else writes it
        try:
            tmp = Path(tempfile.mkdtemp(prefix=f".{target.name[:100]}{STAGE_TAG}", dir=target.parent))
        except OSError as e:  # e.g. a parent is a file, or no permission
            raise _os_error(f"cannot create the output folder {quote(out_dir)}", e) from None
        try:
            tmp.chmod(DIR_MODE)  # mkdtemp makes it private; the output folder is an ordinary one
            yield tmp
            write_manifest(tmp, kind)
            with signals_deferred():
                try:
                    replace_folder(tmp, target)
                except OSError as e:
                    raise _os_error(f"cannot replace the output folder {quote(out_dir)}", e) from None
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def staged_files(out_dir):
    """Write a set of files into the folder ``out_dir`` (created) as a whole: yields a hidden
    staging folder inside it; on success every file in it is renamed into ``out_dir``, signals
    held back, and the staging folder removed; on an error or interrupt nothing in ``out_dir``
    changes. Other files in ``out_dir`` stay."""
    if str(out_dir).strip() == "":
        raise UserError("the output folder name is empty")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"output folder {quote(out_dir)} is an existing file")
    with output_lock(Path(os.path.realpath(out_dir)), shown=out_dir):
        yield from _staged_files(out_dir)


def _staged_files(out_dir: Path):
    created = not out_dir.exists()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        for stale in out_dir.glob(f".staging{STAGE_TAG}*"):  # a killed writer's (we hold the lock)
            shutil.rmtree(stale, ignore_errors=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".staging{STAGE_TAG}", dir=out_dir))
    except OSError as e:
        raise _os_error(f"cannot create the output folder {quote(out_dir)}", e) from None
    done = False
    try:
        yield tmp
        names = sorted(p.name for p in tmp.iterdir())
        for name in names:
            existing = out_dir / name
            if existing.exists() and not existing.is_file():
                raise UserError(f"cannot write {quote(existing)}: it is not a regular file")
        with signals_deferred():
            for name in names:
                os.replace(tmp / name, out_dir / name)
        done = True
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if created and not done:
            with contextlib.suppress(OSError):
                out_dir.rmdir()  # a folder made for this set, still empty
