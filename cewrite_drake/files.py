"""The output contract: the one implementation of how every ``cewrite`` command writes.

* **Files** (:func:`atomic_open`): written to a temporary name beside the target and renamed
  over it, so a crash never leaves half a file; an existing target that is not a regular file
  (a folder, a device such as ``/dev/full``, a FIFO) and a target that is also an input are refused.
* **Folders** (:func:`staged_output_dir`): ``--out`` is never empty, the root, the home folder,
  the working folder or one of its parents, nor a folder holding an input. An existing folder is
  replaced only if it is a previous cewrite output (it holds the :data:`MARKER` file every
  output folder gets) or is empty, or with ``force``. The new content is staged beside it and
  swapped in with one atomic rename (Linux ``renameat2(RENAME_EXCHANGE)``; elsewhere two
  renames), the old one removed after, with SIGINT and SIGTERM held back during the swap: an
  interrupt at any instant leaves the complete old or the complete new output. A symlink given
  as ``--out`` keeps pointing at the folder it names, which gets the new content.
* **File sets** (:func:`staged_files`): a set of files written into an existing folder (the
  figures of ``cewrite report``) is staged and renamed in together, signals held back.

Only the standard library; every failure is a one-line :class:`~cewrite_drake.errors.UserError`.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import shutil
import signal
import stat
import tempfile
import threading
from pathlib import Path

from .errors import UserError

#: The file every output folder holds: what makes it replaceable by the next run.
MARKER = ".cewrite-output"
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
def atomic_open(path, mode: str = "wb"):
    """Open a temporary file beside ``path`` for writing; rename it to ``path`` on success.

    On any exception (and on SIGINT/SIGTERM in the CLI) the temporary file is removed and
    ``path`` keeps its old content. A folder that cannot be created or written, an empty path,
    or a ``path`` that exists and is not a regular file is a :class:`UserError`.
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
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name[:100]}.", dir=path.parent)
    except OSError as e:  # e.g. a parent is a file, or no permission
        raise _os_error(f"cannot write {quote(path)}", e) from None
    try:
        with os.fdopen(fd, mode) as f:
            yield f
        os.chmod(tmp, FILE_MODE)
        try:
            os.replace(tmp, path)
        except OSError as e:
            raise _os_error(f"cannot write {quote(path)}", e) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    with atomic_open(path, "w") as f:
        f.write(text)
    return Path(path)


# ----------------------------------------------------------------------------- folders


def _is_within(inner: Path, outer: Path) -> bool:
    return inner == outer or outer in inner.parents


def check_output_folder(out_dir, *, inputs=(), force: bool = False, what: str = "--out") -> Path:
    """The real folder that ``out_dir`` names, if a command may replace it; else :class:`UserError`.

    Refused: an empty name, the root, the home folder or a parent of it, the working folder or
    a parent of it, a folder that holds (or is) one of ``inputs``, an existing file, a broken
    symlink, and an existing non-empty folder without :data:`MARKER` unless ``force``.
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
        if not force and not (real / MARKER).is_file() and any(real.iterdir()):
            raise UserError(f"{what} {quote(out_dir)} exists and is not a cewrite output (it has no {MARKER}); "
                            "give a new folder, or --force to replace it")
    return real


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
    old = Path(tempfile.mkdtemp(prefix=f".{target.name[:100]}.old.", dir=target.parent))
    os.rename(target, old / "content")
    try:
        os.rename(new, target)
    except BaseException:
        os.rename(old / "content", target)  # put the old one back
        raise
    finally:
        shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def staged_output_dir(out_dir, *, inputs=(), force: bool = False, marker: str = "cewrite\n"):
    """Write an output folder all at once (see the module doc): yields a temporary folder beside
    ``out_dir``, checked first with :func:`check_output_folder`.

    On success the staged folder gets :data:`MARKER` (holding ``marker``) and replaces
    ``out_dir``; on any error or interrupt it is removed and ``out_dir`` is left as it was.
    """
    target = check_output_folder(out_dir, inputs=inputs, force=force)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name[:100]}.", dir=target.parent))
    except OSError as e:  # e.g. a parent is a file, or no permission
        raise _os_error(f"cannot create the output folder {quote(out_dir)}", e) from None
    try:
        tmp.chmod(DIR_MODE)  # mkdtemp makes it private; the output folder is an ordinary one
        yield tmp
        (tmp / MARKER).write_text(marker)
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
    created = not out_dir.exists()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".staging.", dir=out_dir))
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
