"""Writing outputs so that an interrupted run leaves no partial result behind.

One mechanism for every output folder (`mbd sil`, `cosim`, `codegen`, `fmu`, `cross`, trees in the
build cache):

- **Only our own folders are replaced.** Every folder this tool makes holds a marker file
  (``.mbd-output``, naming the kind of output). ``--out`` may point at nothing, at an empty folder
  or at a folder with the marker of the same kind; anything else (a folder of the user's, a regular
  file, a symbolic link, ``.``, ``..``, the project's root, ``$HOME``, a folder that contains one of
  them; the project's ``build/`` itself, the compile cache and the PIL's and HIL's work folders, or a
  folder that contains one of them) is refused with a one-line ModelError before any work starts.
  Inside the project's ``build/`` (the tool's own, removed by ``make clean``) output folders from
  before the markers are replaced.
- **Old or new at every instant, even under SIGKILL.** The new output is written into a hidden
  sibling ``.<name>.tmp-<pid>-<random>`` (same file system) and swapped in with one
  ``renameat2(RENAME_EXCHANGE)``: the old and the new folder trade places atomically, so ``out`` is
  always a complete folder; the old one, now under the temporary name, is removed afterwards. Why
  not a symlink ``out -> .out.v<n>`` swapped with ``os.replace``: ``generated/`` is tracked by git,
  which would then track a link, and users and tools that copy, archive or ``rm -r out/*`` expect a
  folder. Where the kernel or file system lacks ``RENAME_EXCHANGE`` (not Linux, old kernels, some
  network file systems) the fallback renames the old folder aside (``.<name>.old-<pid>-<random>``)
  and the new one in; a kill between the two renames leaves the old folder aside, and the next run
  puts it back before anything else (so the previous output is never lost, but for that moment
  ``out`` is missing).
- **Leftovers of killed runs are removed by the next run.** The owner of a temporary folder holds an
  ``flock`` on its marker for as long as it lives (no PID-reuse or PID-namespace confusion); the
  next run beside the same ``out`` removes every temporary folder whose marker is not locked.
- **Permissions follow the umask** (0755 folders and 0644 files by default): ``tempfile`` creates
  0700 folders and 0600 files, which other users of a shared machine could not read.

Test hooks (environment): ``MBD_TEST_SWAP_PAUSE=<step>:<seconds>`` prints ``mbd-test: paused at
<step>`` on stderr and sleeps at that step (``before-swap``, ``before-create``, ``after-exchange``,
``between-renames``) so that a test can SIGKILL the process there; ``MBD_TEST_SWAP_FALLBACK=1`` forces
the fallback.
"""
from __future__ import annotations

import ctypes
import errno
import os
import re
import secrets
import shutil
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from mbd.core.errors import ModelError
from mbd.core import paths

try:                    # POSIX; without it leftovers are recognised by their dead PID alone
    import fcntl
except ImportError:     # pragma: no cover
    fcntl = None

MARKER = ".mbd-output"
_SIGNATURE = "mbd output folder"
_LOCKS: dict[str, object] = {}          # temporary folder -> open, flock'ed marker file
_LEFTOVER = re.compile(r"^\.(?P<name>.+)\.(?P<what>tmp|old)-(?P<pid>\d+)-[0-9a-f]+$")


# --- permissions ----------------------------------------------------------------
def umask() -> int:
    """The process umask, read without changing it where /proc allows (thread-safe)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except OSError:
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old


def follow_umask(path: Path, folder: bool = False) -> None:
    """Give ``path`` the mode a plain ``open``/``mkdir`` would have given it (tempfile uses 0600/0700)."""
    os.chmod(path, (0o777 if folder else 0o666) & ~umask())


# --- single files -----------------------------------------------------------------
def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale_temp_files(path: Path) -> None:
    """Temporary files ``.<name>.<pid>.<random>.tmp`` of dead processes beside ``path``."""
    for p in path.parent.glob(f".{glob_escape(path.name)}.*.tmp"):
        m = re.match(rf"^\.{re.escape(path.name)}\.(\d+)\.[^.]+\.tmp$", p.name)
        if m and not pid_alive(int(m.group(1))):
            p.unlink(missing_ok=True)


def glob_escape(name: str) -> str:
    return re.sub(r"([*?\[])", r"[\1]", name)


@contextmanager
def atomic_file(path: Path):
    """A new temporary file beside ``path`` (binary, for writing), renamed over ``path`` when the block
    ends without an error: ``path`` is the old file or the whole new one, and a link at ``path`` is
    replaced by the file, never written through."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temp_files(path)
    tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    try:
        with open(tmp, "xb") as fh:     # open() follows the umask; "x": a new file, not a link's target
            yield fh
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it over ``path``."""
    with atomic_file(path) as fh:
        fh.write(data)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


# --- output folders ---------------------------------------------------------------
def marker_kind(folder: Path) -> str | None:
    """The kind of output named by ``folder``'s marker, or None when it has none."""
    try:
        first = (Path(folder) / MARKER).read_text(errors="replace").splitlines()[:1]
    except OSError:
        return None
    m = re.match(rf"^{_SIGNATURE} \(kind: ([\w-]+)\)$", first[0]) if first else None
    return m.group(1) if m else None


def marker_text(kind: str, note: str | None = None) -> str:
    return (f"{_SIGNATURE} (kind: {kind})\nMade by the mbd toolchain; "
            + (note or "the next run with this output folder replaces the whole folder. Do not keep your own "
                       "files here.") + "\n")


def _protected() -> dict[Path, str]:
    """Folders an output may never be, nor contain: what each is (for the message)."""
    out = {Path("/"): "the file-system root", Path.cwd().resolve(): "the current folder",
           paths.root(): "the project's root"}
    try:
        out.setdefault(Path.home().resolve(), "the home folder")
    except (KeyError, RuntimeError):   # no home directory known
        pass
    # the tool's own working folders: the build tree, the compile cache, the PIL's and the HIL's builds
    # (extracted newlib, firmware); an output in them would replace what every later run reuses
    for folder, what in ((paths.project().build, "the build tree"), (paths.cache_dir(), "the compile cache"),
                         (paths.build_dir("pil"), "the PIL's work folder"),
                         (paths.build_dir("hil"), "the HIL's work folder")):
        out.setdefault(Path(os.path.abspath(folder)), what)
    return out


def check_out(out: Path, kind: str) -> Path:
    """``out`` as an absolute path if this tool may (re)place it with ``kind`` output; else ModelError."""
    text = str(out)
    absolute = Path(os.path.abspath(out))     # lexical: '.', '..' and 'a/..' are what they name
    if absolute.name in ("", ".", ".."):
        raise ModelError(f"--out {text!r}: refusing to replace the file-system root")
    target = absolute.parent.resolve() / absolute.name
    for p, what in _protected().items():
        if p == target or p.is_relative_to(target):
            raise ModelError(f"--out {text!r}: refusing to replace {target}: it is or contains {what} "
                             f"(allowed: a new folder, or one made by mbd)")
    if os.path.islink(target):
        raise ModelError(f"--out {text!r}: is a symbolic link; refusing to replace it (allowed: a new folder, "
                         f"or one made by mbd)")
    if not os.path.lexists(target):
        return target
    if not target.is_dir():
        raise ModelError(f"--out {text!r}: is a file, not a folder made by mbd; refusing to replace it")
    found = marker_kind(target)
    if found is None:
        try:
            empty = not any(os.scandir(target))
        except OSError as exc:
            raise ModelError(f"--out {text!r}: cannot read it ({exc.strerror})") from None
        # inside the project's build/ (the tool's own: ignored by git, removed by `make clean`) output
        # folders from before the markers are replaced; build/ itself and the folders the tool works in
        # are refused above; anywhere else a folder without the marker is the user's
        build = paths.project().build.resolve()
        if not empty and not (target.is_relative_to(build) and target != build):
            raise ModelError(f"--out {text!r}: exists and was not made by mbd (no {MARKER} marker); refusing to "
                             f"replace it (allowed: a new or empty folder, or one made by mbd; an output of an "
                             f"mbd older than the markers has to be removed once by hand)")
    elif found != kind:
        raise ModelError(f"--out {text!r}: holds mbd {found} output, not {kind} output; refusing to replace it")
    return target


def _try_lock(fh) -> bool:
    if fcntl is None:
        return True
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError:
        return False


def _owner_gone(folder: Path, pid: int) -> bool:
    """True when no live process owns ``folder``: its marker can be locked, or (no marker) its PID is dead."""
    try:
        with open(folder / MARKER, "rb") as fh:
            return _try_lock(fh)       # closing the file releases the probe's lock
    except FileNotFoundError:
        return not pid_alive(pid)
    except OSError:
        return False


def remove_leftovers(target: Path) -> None:
    """Temporary folders of dead runs beside ``target``; an old output set aside by a run killed in the
    fallback swap is put back when ``target`` is missing."""
    try:
        entries = list(os.scandir(target.parent))
    except OSError:
        return
    for e in sorted(entries, key=lambda e: e.name):
        m = _LEFTOVER.match(e.name)
        if not m or m.group("name") != target.name or not e.is_dir(follow_symlinks=False):
            continue
        p = Path(e.path)
        if str(p) in _LOCKS or not _owner_gone(p, int(m.group("pid"))):
            continue
        if m.group("what") == "old" and not os.path.lexists(target):
            try:
                os.rename(p, target)
                continue
            except OSError:
                pass
        shutil.rmtree(p, ignore_errors=True)


def temp_dir_beside(out: Path, kind: str = "output") -> Path:
    """An empty temporary folder next to ``out`` for ``kind`` output (same file system, so the swap is a
    rename), after checking that ``out`` may be replaced and removing leftovers of killed runs."""
    target = check_out(out, kind)
    above = target.parent
    while not os.path.lexists(above) and above != above.parent:
        above = above.parent
    if not above.is_dir():
        raise ModelError(f"--out {str(out)!r}: {above} is a file, not a folder")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ModelError(f"--out {str(out)!r}: cannot create the folder {target.parent} ({exc.strerror})") from None
    remove_leftovers(target)
    tmp = target.parent / f".{target.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}"
    try:
        os.mkdir(tmp)                   # 0777 & ~umask
        fh = open(tmp / MARKER, "w")
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise ModelError(f"--out {str(out)!r}: cannot write in {target.parent} ({exc.strerror})") from None
    _try_lock(fh)
    fh.write(marker_text(kind))
    fh.flush()
    _LOCKS[str(tmp)] = fh
    return tmp


def _release(tmp: Path) -> None:
    fh = _LOCKS.pop(str(tmp), None)
    if fh is not None:
        fh.close()


def discard(tmp: Path) -> None:
    """Remove an unfinished temporary folder."""
    shutil.rmtree(tmp, ignore_errors=True)
    _release(tmp)


_RENAME_NOREPLACE, _RENAME_EXCHANGE, _AT_FDCWD = 1, 2, -100
try:
    _renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    _renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
except (OSError, AttributeError, TypeError):   # pragma: no cover - not glibc >= 2.28
    _renameat2 = None


def _rename2(src: Path, dst: Path, flags: int) -> bool:
    """renameat2(src, dst, flags); False when the kernel or the file system does not support ``flags``."""
    if _renameat2 is None or os.environ.get("MBD_TEST_SWAP_FALLBACK") == "1":
        return False
    if _renameat2(_AT_FDCWD, os.fsencode(src), _AT_FDCWD, os.fsencode(dst), flags) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(src), None, str(dst))


def _pause(step: str) -> None:
    hook = os.environ.get("MBD_TEST_SWAP_PAUSE", "")
    if hook.partition(":")[0] == step:
        sys.stderr.write(f"mbd-test: paused at {step}\n")
        sys.stderr.flush()
        time.sleep(float(hook.partition(":")[2] or 30))


def swap_in(tmp: Path, out: Path, kind: str | None = None) -> None:
    """Replace the folder ``out`` by the complete folder ``tmp`` (see the module doc)."""
    kind = kind or marker_kind(tmp) or "output"
    _pause("before-swap")
    try:
        for _ in range(20):            # each retry follows a concurrent run that created or swapped ``out``
            target = check_out(out, kind)
            if not os.path.lexists(target):
                _pause("before-create")
                try:
                    if not _rename2(tmp, target, _RENAME_NOREPLACE):
                        os.rename(tmp, target)     # onto nothing (or, racing, an empty folder)
                    return
                except OSError as exc:
                    if exc.errno in (errno.EEXIST, errno.ENOTEMPTY):
                        continue
                    raise
            if _rename2(tmp, target, _RENAME_EXCHANGE):
                _pause("after-exchange")
                shutil.rmtree(tmp, ignore_errors=True)     # the old output, now under the temporary name
                return
            if _fallback_swap(tmp, target):
                return
        raise ModelError(f"--out {str(out)!r}: other runs keep replacing it; try again")
    finally:
        _release(tmp)


def _fallback_swap(tmp: Path, target: Path) -> bool:
    """Old aside, new in (no RENAME_EXCHANGE). False when a concurrent run got in between (retry)."""
    old = target.parent / f".{target.name}.old-{os.getpid()}-{secrets.token_hex(4)}"
    lock = None
    try:
        try:   # hold the old output's marker so that no other run takes the set-aside folder for a leftover
            lock = open(target / MARKER, "rb")
            if fcntl is not None:
                fcntl.flock(lock.fileno(), fcntl.LOCK_EX)
        except FileNotFoundError:
            pass
        try:
            os.rename(target, old)
        except FileNotFoundError:
            return False
        _pause("between-renames")
        try:
            os.rename(tmp, target)
        except OSError as exc:
            if exc.errno in (errno.EEXIST, errno.ENOTEMPTY):
                shutil.rmtree(old, ignore_errors=True)
                return False
            os.rename(old, target)
            raise
    finally:
        if lock is not None:
            lock.close()
    shutil.rmtree(old, ignore_errors=True)
    return True


@contextmanager
def output_dir(out: Path, kind: str):
    """``with output_dir(out, "fmu") as tmp:`` write into ``tmp``; swapped in whole on success, removed on
    any error or interruption."""
    tmp = temp_dir_beside(out, kind)
    try:
        yield tmp
    except BaseException:
        discard(tmp)
        raise
    swap_in(tmp, out, kind)
