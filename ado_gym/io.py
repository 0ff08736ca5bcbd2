"""Safe writes: nothing the package writes is ever left half-written or mixed.

- ``atomic_write_bytes`` / ``atomic_write_text``: one file via a temp file in the same
  folder, ``fsync`` and a rename, then an ``fsync`` of the folder so the rename itself
  survives a power cut.
- ``install_folder``: a set of files (weights and their metadata) as one unit: written to
  a temp folder, then swapped in with one rename, so an interrupt leaves the old set or
  the new one, never a mix.
- ``FolderLock``: one run at a time per output folder (an ``flock``, released by the OS
  when its process dies, so a lock left by a killed run is taken over).
- ``clean_stale_temps``: removes the ``.tmp-*`` files a killed writer left behind.

A write that the OS refuses (read-only folder, disk full, name too long) raises an
``AdoGymError`` naming the path (and, for a full disk, the file system and its free
space); the partial temp file or folder is removed first. A target that exists and is
not a regular file (a device, a FIFO, a socket) is never replaced: ``os.replace`` would
swap the device node for a file.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import functools
import glob
import inspect
import os
import re
import shutil
import signal
import stat
import tempfile
import time

from ado_gym.errors import AdoGymError, ConfigError

_UMASK = os.umask(0)
os.umask(_UMASK)
#: Prefix of every temp file and folder the package writes.
TMP_PREFIX = ".tmp-"
#: Temp files older than this (s) belong to a killed writer: every write takes far less.
STALE_AFTER_S = 600.0
#: Longest file name most file systems take (ext4, xfs, btrfs, tmpfs).
NAME_MAX = 255
#: The names ``tempfile.mkstemp``/``mkdtemp`` give with ``TMP_PREFIX`` and a ``-name`` suffix.
_TMP_NAME = re.compile(r"^\.tmp-[a-z0-9_]{8}-.")


def _tmp_suffix(name: str) -> str:
    """``-name`` shortened so that prefix + 8 random characters + suffix fit ``NAME_MAX``."""
    room = NAME_MAX - len(TMP_PREFIX) - 8 - 1
    return "-" + name[-room:]


def fsync_dir(folder: str | os.PathLike) -> None:
    """Flush a folder's entries (renames, new files) to disk; a no-op where unsupported."""
    try:
        fd = os.open(os.fspath(folder), os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems cannot fsync a folder
    finally:
        os.close(fd)


def mount_point(path: str | os.PathLike) -> str:
    """The mount point of the file system ``path`` (or its nearest existing folder) is on."""
    probe = os.path.abspath(os.fspath(path))
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    while not os.path.ismount(probe):
        probe = os.path.dirname(probe)
    return probe


#: The errors of a full disk or an exhausted quota.
DISK_FULL = (errno.ENOSPC, errno.EDQUOT)


class DiskFullError(AdoGymError):
    """A write failed for lack of space; the message names the disk and its free space."""


#: How C libraries that do not raise ``OSError`` report ENOSPC (HDF5 through h5py:
#: ``RuntimeError(... errno = 28, error message = 'No space left on device' ...)``).
_DISK_FULL_TEXT = re.compile(r"errno = (28|122)\b|No space left on device|Disk quota exceeded")


def disk_full_error(exc: BaseException) -> OSError | None:
    """The ENOSPC (or EDQUOT) behind ``exc``, if a full disk is its cause: an ``OSError``
    with that errno in its chain of causes, or a library error whose message quotes it."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno in DISK_FULL:
            return exc
        if not isinstance(exc, DiskFullError) and _DISK_FULL_TEXT.search(str(exc)):
            return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        exc = exc.__cause__ or exc.__context__
    return None


def _write_error(path: str, exc: OSError) -> AdoGymError:
    """The one-line error of a write the OS refused (``DiskFullError`` for a full disk)."""
    reason = exc.strerror or type(exc).__name__
    if exc.errno in DISK_FULL:
        disk = mount_point(path)
        try:
            free = shutil.disk_usage(disk).free / 1e6
            where = f"the disk mounted at {disk} ({free:.0f} MB free)"
        except OSError:
            where = f"the disk mounted at {disk}"
        return DiskFullError(
            f"cannot write {path}: {reason} on {where}; the partial output was removed: "
            "free space there or give an --out on another disk"
        )
    if exc.errno == errno.ENAMETOOLONG:
        reason += f" (a file name may have at most {NAME_MAX} characters)"
    return AdoGymError(
        f"cannot write {path}: {reason}; choose a writable folder and a shorter name"
    )


def check_not_special(path: str | os.PathLike, what: str = "output") -> None:
    """Refuse a ``path`` that exists as a device, FIFO or socket (from ``lstat``, without
    opening it): a write would replace the node, or block on the FIFO.

    Raises:
        ConfigError: naming ``what`` and ``path``.
    """
    try:
        mode = os.lstat(os.fspath(path)).st_mode
    except OSError:
        return  # missing (or unreadable: the write reports it)
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode) or stat.S_ISLNK(mode)):
        kind = "a FIFO" if stat.S_ISFIFO(mode) else "a device or socket"
        raise ConfigError(
            f"{what}: {os.fspath(path)} is {kind}, not a file; it is never replaced: "
            "give the path of a regular file or a new name"
        )


def check_writable(path: str | os.PathLike, what: str = "output", folder: bool = False) -> str:
    """``path`` if a file (or, with ``folder``, a folder) can be written there, checked
    without writing anything, so a command can refuse a bad output before its work.

    Refused: a file where a folder is wanted and the other way round, a name longer than
    ``NAME_MAX``, and a location whose nearest existing folder is not writable.

    Raises:
        ConfigError: naming ``what`` (e.g. ``"--out"``) and ``path``.
    """
    path = os.fspath(path)
    if not path:
        raise ConfigError(f"{what}: empty path")
    check_not_special(path, what)
    full = os.path.abspath(path)
    if folder and os.path.exists(full) and not os.path.isdir(full):
        raise ConfigError(f"{what}: {path} is a file; give a folder")
    if not folder and (os.path.isdir(full) or path.endswith(os.sep)):
        raise ConfigError(f"{what}: {path} is a folder; give a file name")
    too_long = [p for p in full.split(os.sep) if len(os.fsencode(p)) > NAME_MAX]
    if too_long:
        raise ConfigError(
            f"{what}: the name {too_long[0][:40]}... has more than {NAME_MAX} characters"
        )
    probe = full if folder and os.path.isdir(full) else os.path.dirname(full)
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        raise ConfigError(f"{what}: cannot write {path}: {probe} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"{what}: cannot write {path}: {probe} is not writable")
    return path


def clean_stale_temps(
    folder: str | os.PathLike,
    min_age_s: float = STALE_AFTER_S,
    recursive: bool = False,
    max_depth: int = 3,
) -> list[str]:
    """Remove the temp files and folders this package leaves when killed mid-write
    (``.tmp-`` + 8 random characters + ``-name``) older than ``min_age_s`` in ``folder``.

    Args:
        recursive: also in subfolders, ``max_depth`` levels down (files only there: a batch
            output's ``logs/<selector>/`` folders).

    Call it with ``min_age_s=0`` only while holding the folder's ``FolderLock`` (no other
    writer can be mid-write then). Returns the removed paths.
    """
    folder = os.path.abspath(os.fspath(folder))
    removed = []
    now = time.time()
    base_depth = folder.rstrip(os.sep).count(os.sep)
    walk = os.walk(folder) if recursive else [(folder, [], [])]
    for root, dirs, _ in walk:
        depth = root.rstrip(os.sep).count(os.sep) - base_depth
        if depth >= max_depth:
            dirs[:] = []
        try:
            entries = list(os.scandir(root))
        except OSError:
            continue
        for entry in entries:
            if not _TMP_NAME.match(entry.name):
                continue
            try:
                is_dir = entry.is_dir(follow_symlinks=False)
                if (is_dir and depth > 0) or now - entry.stat(
                    follow_symlinks=False
                ).st_mtime < min_age_s:
                    continue
                if is_dir:
                    shutil.rmtree(entry.path)
                else:
                    os.unlink(entry.path)
                removed.append(entry.path)
            except OSError:
                pass  # gone already, or not ours to remove
    return removed


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temp file in the same folder and a rename.

    A crash or Ctrl-C leaves either the old file or the new one, never a torn one.

    Raises:
        ConfigError: ``path`` is a device, FIFO or socket (never replaced).
        AdoGymError: the OS refused the write (the message names ``path``; for a full
            disk, the disk, after the temp file is removed).
    """
    path = os.fspath(path)
    check_not_special(path)
    folder = os.path.dirname(os.path.abspath(path))
    name = os.path.basename(path)
    try:
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=TMP_PREFIX, suffix=_tmp_suffix(name))
    except OSError as exc:
        raise _write_error(path, exc) from exc
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise _write_error(path, exc) from exc
        raise
    fsync_dir(folder)
    _clean_own_temps(folder, name)


def _clean_own_temps(folder: str, name: str) -> None:
    """Stale temp files of this target only (cheap: no listing of unrelated files)."""
    now = time.time()
    for tmp in glob.glob(
        os.path.join(glob.escape(folder), TMP_PREFIX + "*" + glob.escape(_tmp_suffix(name)))
    ):
        with contextlib.suppress(OSError):
            if now - os.stat(tmp).st_mtime > STALE_AFTER_S:
                os.unlink(tmp)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """``atomic_write_bytes`` for UTF-8 text."""
    atomic_write_bytes(path, text.encode("utf-8"))


# -- folders as one unit ---------------------------------------------------------------------

_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: str, b: str) -> bool:
    """Swap two paths in one atomic step (Linux ``renameat2``); False where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_uint,
    ]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False  # the file system or kernel cannot exchange
    raise OSError(err, os.strerror(err), b)


@contextlib.contextmanager
def _signals_deferred():
    """Hold SIGINT/SIGTERM back for a few system calls that must not be split."""
    sigs = {signal.SIGINT, signal.SIGTERM}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    except (AttributeError, ValueError, OSError):
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def check_install_target(dest: str | os.PathLike, names) -> str:
    """``dest`` (absolute) if ``install_folder`` may put the files ``names`` there: a new
    folder, or one that holds nothing but files of those names (an earlier set).

    Raises:
        ConfigError: ``dest`` is a file, cannot be written, or holds other files (they
            would be lost: give a new or empty folder).
    """
    dest = os.path.abspath(check_writable(os.fspath(dest), "--out", folder=True))
    if os.path.isdir(dest):
        other = sorted(
            n for n in os.listdir(dest) if n not in names and not n.startswith(TMP_PREFIX)
        )
        if other:
            raise ConfigError(
                f"{dest} holds other files ({', '.join(other[:5])}); these files "
                "are written as one set into a folder of their own: give a new "
                "or empty folder"
            )
    return dest


def install_folder(dest: str | os.PathLike, files: dict[str, bytes]) -> None:
    """Make ``dest`` a folder holding exactly ``files`` (``{name: content}``), as one unit.

    The files are written and flushed in a temp folder next to ``dest``, which then takes
    ``dest``'s place in one atomic exchange (Linux) or two renames with SIGINT/SIGTERM held
    back; the old folder is removed afterwards. Readers see the old set or the new one.

    Raises:
        ConfigError: ``dest`` is not a possible target (``check_install_target``).
        AdoGymError: the OS refused a write.
    """
    dest = check_install_target(dest, files)
    parent, name = os.path.split(dest)
    try:
        os.makedirs(parent, exist_ok=True)
        clean_stale_temps(parent)
        tmp = tempfile.mkdtemp(dir=parent, prefix=TMP_PREFIX, suffix=_tmp_suffix(name))
    except OSError as exc:
        raise _write_error(dest, exc) from exc
    try:
        for fname, data in files.items():
            with open(os.path.join(tmp, fname), "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(os.path.join(tmp, fname), 0o666 & ~_UMASK)
        os.chmod(tmp, 0o777 & ~_UMASK)
        fsync_dir(tmp)
        with _signals_deferred():
            if not os.path.isdir(dest):
                os.rename(tmp, dest)
            elif not _exchange(tmp, dest):
                old = tempfile.mkdtemp(dir=parent, prefix=TMP_PREFIX, suffix=_tmp_suffix(name))
                os.rename(dest, os.path.join(old, name))
                os.rename(tmp, dest)
                tmp = old
        fsync_dir(parent)
    except OSError as exc:
        raise _write_error(dest, exc) from exc
    finally:
        if os.path.isdir(tmp):
            shutil.rmtree(tmp, ignore_errors=True)


# -- one run per output folder ----------------------------------------------------------------

#: Name of the lock file ``FolderLock`` keeps in a folder.
LOCK_NAME = ".ado-gym.lock"


class FolderLock:
    """Exclusive use of an output folder by one process, as a context manager.

    A second run on the same folder fails at once with an ``AdoGymError`` naming the
    process that holds it. The lock is an ``flock`` on ``FOLDER/.ado-gym.lock``: the OS
    drops it when the holding process exits or is killed, so a lock left behind by a
    dead run is simply taken over.

    Args:
        folder: created if missing.
        what: the command, for the message (e.g. ``"ado-gym compare"``).
    """

    def __init__(self, folder: str | os.PathLike, what: str = "another ado-gym run") -> None:
        self.folder = os.fspath(folder)
        self.what = what
        self.path = os.path.join(self.folder, LOCK_NAME)
        self._fd: int | None = None

    def acquire(self) -> FolderLock:
        try:
            os.makedirs(self.folder, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666 & ~_UMASK)
        except OSError as exc:
            raise _write_error(self.path, exc) from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise _write_error(self.path, exc) from exc
            holder = ""
            with contextlib.suppress(OSError, ValueError):
                with open(self.path) as fh:
                    holder = f" (pid {int(fh.read().split()[0])})"
            raise AdoGymError(
                f"{self.folder} is in use by {self.what}{holder}; wait for it "
                "to finish or give another --out folder"
            ) from None
        try:  # the holder's pid, for the message of a second run (a full disk fails here)
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()} {time.strftime('%Y-%m-%dT%H:%M:%S')}\n".encode())
        except OSError as exc:
            os.close(fd)
            raise _write_error(self.path, exc) from exc
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing drops the flock
            self._fd = None

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def holds_out_lock(what: str):
    """Decorator: the function runs holding the ``FolderLock`` of its ``out`` argument, after
    removing the temp files a killed run left there (no other writer can be mid-write).

    A second run on the same folder fails at once with a one-line ``AdoGymError``. A full
    disk during the run removes what the run wrote (the whole folder if the run made it,
    else its temp files) and ends in a ``DiskFullError`` naming the disk.
    """

    def decorate(fn):
        signature = inspect.signature(fn)

        @functools.wraps(fn)
        def locked(*args, **kwargs):
            bound = signature.bind(*args, **kwargs)
            bound.apply_defaults()  # ``out`` may be left at its default
            out = bound.arguments["out"]
            check_writable(out, "--out", folder=True)
            existed = os.path.isdir(out)
            with FolderLock(out, what):
                clean_stale_temps(out, min_age_s=0, recursive=True)
                try:
                    return fn(*args, **kwargs)
                except Exception as exc:
                    full = None if isinstance(exc, DiskFullError) else disk_full_error(exc)
                    if full is None and not isinstance(exc, DiskFullError):
                        raise
                    if existed:
                        clean_stale_temps(out, min_age_s=0, recursive=True)
                    else:  # everything in it is this run's partial output
                        shutil.rmtree(out, ignore_errors=True)
                    if full is None:
                        raise
                    raise _write_error(out, full) from exc

        return locked

    return decorate
