"""Compiled NLPs on disk: each distinct C source is compiled once and reused by every process.

The cache folder is ``$VIAPOINT_CACHE/jit``, else ``$XDG_CACHE_HOME/viapoint/jit``
(``~/.cache/viapoint/jit``). It holds

* ``nlp_<digest>.so``: a compiled library, named by the SHA-256 of its C
  source and compiler flags;
* ``nlp_<digest>.so.sha256``: the SHA-256 of that library's bytes, written
  after the library was moved into place by an atomic rename;
* ``build-*/``: a compile in progress (casadi writes its C code there).

**Integrity.** A library is handed to casadi (which dlopens it) only after
its bytes were read and matched against its checksum; a library that is
truncated, altered, planted without a checksum, a link or owned by another
user is compiled again and replaced. The checksum detects torn and stray
files; it cannot stop someone who may write the folder, so a folder owned by
another user, or writable by group or others, is refused (:class:`CacheError`).
When the home cache cannot be created or written (a read-only home), the
fallback is ``<temp>/viapoint-jit-<uid>``, which must be a real directory of
this user with mode 0700; anything else there is refused, never reused.

**Size.** After each compile the least recently used libraries are deleted
until the folder holds at most ``CACHE_CAP_BYTES`` (128 MiB: about 100 IPOPT
structures of 0.8-1.2 MB; a default learn run needs one library of 90 kB,
Newton's functions). Build folders
older than ``STALE_BUILD_S`` are the leftovers of killed compiles and are
removed. ``viapoint cache --info`` reports the folder, ``viapoint cache
--clear`` empties it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import os
import shutil
import stat
import subprocess
import tempfile
import time
from pathlib import Path

from viapoint.errors import CacheError, PlanningError

log = logging.getLogger("viapoint.nlp_cache")

#: Compiler flags for the NLP's C code (measured: -O1 compiles in 2-3 s; -O3 is no faster). No fused
#: multiply-adds, so that compiled code gives casadi's virtual machine's results bit for bit on
#: every target.
JIT_FLAGS = "-O1 -ffp-contract=off -fPIC -shared"
#: Most bytes the libraries of one cache folder may take; least recently used ones go first.
CACHE_CAP_BYTES = 128 * 2**20
#: A build folder older than this [s] belongs to a killed compile (a compile takes 2-3 s).
STALE_BUILD_S = 600.0
LIBRARY_GLOB = "nlp_*.so"
CHECKSUM_SUFFIX = ".sha256"
BUILD_PREFIX = "build-"
#: Build folders of earlier versions (``tempfile.TemporaryDirectory``'s names).
LEGACY_BUILD_PREFIX = "tmp"


# -- the folder ---------------------------------------------------------------------
def jit_cache_dir() -> Path:
    """Where compiled NLPs are kept: $VIAPOINT_CACHE/jit, else $XDG_CACHE_HOME/viapoint/jit (~/.cache)."""
    home = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "viapoint"
    root = os.environ.get("VIAPOINT_CACHE") or home
    return Path(root).absolute() / "jit"  # casadi loads the library by this path, whatever the working folder


def fallback_cache_dir() -> Path:
    """The per-user cache under the system temp folder, used when the home cache is not writable."""
    return Path(tempfile.gettempdir()) / f"viapoint-jit-{os.geteuid()}"


def check_folder(path: Path, private: bool) -> Path:
    """Raise CacheError unless ``path`` is a directory (not a link) of this user that others cannot write.

    ``private``: also unreadable by others (mode 0700), as a folder in the shared temp folder must be.
    """
    try:
        st = os.lstat(path)
    except OSError as exc:
        raise CacheError(f"NLP cache {path} is not usable: {exc.strerror}") from None
    if not stat.S_ISDIR(st.st_mode):
        raise CacheError(f"NLP cache {path} is not a directory (a link or a file); refusing to use it")
    if st.st_uid != os.geteuid():
        raise CacheError(f"NLP cache {path} belongs to user id {st.st_uid}, not to this user ({os.geteuid()}); "
                         "refusing to load libraries from it")
    mode = stat.S_IMODE(st.st_mode)
    if mode & (0o077 if private else 0o022):
        need, fix = ("0700", "700") if private else ("writable by its owner only", "go-w")
        raise CacheError(f"NLP cache {path} has mode {mode:04o}; it must be {need} (chmod {fix} {path}, or remove it)")
    return path


def _writable(path: Path) -> bool:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.mkdir(mode=0o700, exist_ok=True)  # whatever the umask: others never write here
        fd, probe = tempfile.mkstemp(dir=path, prefix=".probe-")
        os.close(fd)
        os.unlink(probe)
        return True
    except OSError:
        return False


def cache_folder() -> Path:
    """The checked cache folder, created if needed (see the module docstring)."""
    if os.environ.get("VIAPOINT_CACHE"):
        path = jit_cache_dir()
        if not _writable(path):
            raise CacheError(f"VIAPOINT_CACHE: cannot create or write the NLP cache {path}")
        return check_folder(path, private=False)
    path = jit_cache_dir()
    if _writable(path):
        return check_folder(path, private=False)
    fallback = fallback_cache_dir()
    try:
        fallback.mkdir(mode=0o700)
    except FileExistsError:
        pass  # checked below: reused only if it is this user's private folder
    except OSError as exc:
        raise CacheError(f"neither the NLP cache {path} nor the fallback {fallback} can be created: "
                         f"{exc.strerror}") from None
    check_folder(fallback, private=True)
    log.warning("NLP cache %s is not writable; using the private fallback %s", path, fallback)
    return fallback


# -- libraries --------------------------------------------------------------------
def checksum_path(library: Path) -> Path:
    return library.with_name(library.name + CHECKSUM_SUFFIX)


def defect(library: Path) -> str | None:
    """Why ``library`` must not be loaded, or None when it is a regular file of this user matching its checksum."""
    try:
        st = os.lstat(library)
    except FileNotFoundError:
        return "it does not exist"
    if not stat.S_ISREG(st.st_mode):
        return "it is not a regular file"
    if st.st_uid != os.geteuid():
        return f"it belongs to user id {st.st_uid}"
    try:
        expected = checksum_path(library).read_text().strip()
    except (OSError, UnicodeDecodeError):
        return "it has no readable checksum"
    with open(library, "rb") as f:
        actual = hashlib.sha256(f.read()).hexdigest()
    return None if actual == expected else "its bytes do not match its checksum"


def compiled_library(solver) -> str:
    """Path of a verified shared library of ``solver``'s functions, compiled once per distinct C source.

    ``solver``: an nlpsol, or anything whose ``generate_dependencies(name)`` writes C code to ``name``.

    casadi's code generator writes only into the working directory, so it
    runs inside a build folder of the cache.
    """
    cache = cache_folder()
    remove_stale_builds(cache)
    build = Path(tempfile.mkdtemp(prefix=BUILD_PREFIX, dir=cache))
    try:
        cwd = os.getcwd()
        os.chdir(build)
        try:
            solver.generate_dependencies("nlp.c")
        finally:
            os.chdir(cwd)
        source = (build / "nlp.c").read_bytes()
        digest = hashlib.sha256(source + JIT_FLAGS.encode()).hexdigest()[:20]
        library = cache / f"nlp_{digest}.so"
        why = defect(library)
        if why is None:
            os.utime(library)  # least recently used goes first
            return str(library)
        if library.exists() or library.is_symlink():
            log.warning("not loading NLP library %s (%s): compiling it again", library, why)
        _compile(build, library)
    finally:
        shutil.rmtree(build, ignore_errors=True)
    evict(cache, CACHE_CAP_BYTES, keep=library)
    return str(library)


def _compile(build: Path, library: Path) -> None:
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        raise PlanningError("no C compiler (gcc or cc) on PATH to compile the NLP", status="compile_failed")
    built = build / "nlp.so"
    # Relative names, so that the library's bytes do not depend on the build folder's random name.
    result = subprocess.run([compiler, *JIT_FLAGS.split(), "nlp.c", "-o", "nlp.so"], cwd=build, capture_output=True,
                            text=True)
    if result.returncode != 0:
        raise PlanningError(f"compiling the NLP failed: {result.stderr[-500:]}", status="compile_failed")
    digest = hashlib.sha256(built.read_bytes()).hexdigest()
    check = build / "nlp.so.sha256"
    check.write_text(digest + "\n")
    # Library first, checksum second, each by an atomic rename: a reader sees whole files only,
    # and one that sees a new library beside an old checksum compiles again rather than loading it.
    os.replace(built, library)
    os.replace(check, checksum_path(library))


# -- housekeeping -------------------------------------------------------------------
def remove_stale_builds(cache: Path, older_than_s: float = STALE_BUILD_S) -> list[Path]:
    """Delete build folders and temporary files older than ``older_than_s`` (left by killed compiles)."""
    now, removed = time.time(), []
    for p in Path(cache).iterdir():
        try:
            st = os.lstat(p)
        except FileNotFoundError:
            continue
        if now - st.st_mtime < older_than_s:
            continue
        if stat.S_ISDIR(st.st_mode) and p.name.startswith((BUILD_PREFIX, LEGACY_BUILD_PREFIX)):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
        elif stat.S_ISREG(st.st_mode) and p.name.startswith(".probe-"):
            p.unlink(missing_ok=True)
            removed.append(p)
    return removed


def _entries(cache: Path) -> list[tuple[Path, os.stat_result]]:
    out = []
    for p in Path(cache).glob(LIBRARY_GLOB):
        try:
            out.append((p, os.lstat(p)))
        except FileNotFoundError:
            continue
    return out


def evict(cache: Path, cap_bytes: int, keep: Path | None = None) -> list[Path]:
    """Delete least recently used libraries (and their checksums) until the folder's libraries fit ``cap_bytes``."""
    libraries = sorted(_entries(cache), key=lambda e: e[1].st_mtime)
    for check in Path(cache).glob(LIBRARY_GLOB + CHECKSUM_SUFFIX):  # a checksum without its library
        if not check.with_name(check.name[: -len(CHECKSUM_SUFFIX)]).exists():
            check.unlink(missing_ok=True)
    total = sum(st.st_size for _, st in libraries)
    removed = []
    for path, st in libraries:
        if total <= cap_bytes:
            break
        if keep is not None and path == keep:
            continue
        path.unlink(missing_ok=True)
        checksum_path(path).unlink(missing_ok=True)
        total -= st.st_size
        removed.append(path)
    return removed


@dataclasses.dataclass(frozen=True)
class CacheInfo:
    """What a cache folder holds."""

    folder: Path
    libraries: int
    verified: int
    bytes: int
    cap_bytes: int
    builds: int


def info() -> CacheInfo:
    """Counts and size of the cache folder's contents."""
    cache = cache_folder()
    libraries = _entries(cache)
    builds = [p for p in cache.iterdir() if p.is_dir() and p.name.startswith((BUILD_PREFIX, LEGACY_BUILD_PREFIX))]
    return CacheInfo(cache, len(libraries), sum(defect(p) is None for p, _ in libraries),
                     sum(st.st_size for _, st in libraries), CACHE_CAP_BYTES, len(builds))


def clear() -> tuple[Path, int, int]:
    """Delete every library, checksum and stale build folder: (folder, files removed, bytes freed).

    Build folders younger than ``STALE_BUILD_S`` belong to compiles running now and are left alone.
    """
    cache = cache_folder()
    files, freed = 0, 0
    for p in list(cache.glob(LIBRARY_GLOB)) + list(cache.glob(LIBRARY_GLOB + CHECKSUM_SUFFIX)):
        try:
            freed += os.lstat(p).st_size
            p.unlink()
            files += 1
        except FileNotFoundError:
            continue
    files += len(remove_stale_builds(cache))
    return cache, files, freed


# -- an index from a structure's description to its library -----------------------------------
# Generating an NLP's C code only to hash it costs about 0.1 s per structure, every process.
# The index maps a digest of everything the code is generated from (the caller's key) to the
# library compiled from that code, so later processes load it without generating anything.
def _index_path(key: str) -> Path:
    return cache_folder() / "index" / f"{key}.txt"


def indexed_library(key: str) -> str | None:
    """The library remembered under ``key`` by :func:`remember_library`, if it is still in the cache and
    passes the same checks as :func:`compiled_library` (its checksum, its owner): else None, and the
    caller generates and compiles the code again."""
    try:
        name = _index_path(key).read_text().strip()
    except (OSError, UnicodeDecodeError, CacheError):
        return None
    if not (name.startswith("nlp_") and name.endswith(".so") and "/" not in name):
        return None  # a damaged index entry: rebuild
    library = cache_folder() / name
    if defect(library) is not None:
        return None
    os.utime(library)  # least recently used goes first
    return str(library)


def remember_library(key: str, library: str) -> None:
    """Remember that ``key`` describes the code compiled into ``library`` (best effort)."""
    path = _index_path(key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(Path(library).name)
        os.replace(tmp, path)
    except (OSError, CacheError):
        pass  # a read-only cache: the next process generates the code again


# -- compiling in the background ---------------------------------------------------------------
#: A lock on a structure being compiled older than this [s] was left by a killed process.
STALE_LOCK_S = 600.0
#: Lowest scheduling priority for background compiles: they use what the run leaves idle.
COMPILE_NICENESS = 19


class Compilation:
    """``solver``'s NLP compiled by :func:`compiled_library` in a forked, low-priority child process.

    The child generates the code, compiles it into the cache and records it
    in the index under ``key``; it finishes even if this process ends first.
    One child per ``key`` at a time across processes (a lock file in the index).
    """

    def __init__(self, solver, key: str):
        self.solver, self.key = solver, key
        self._pid, self._owner = None, os.getpid()
        try:
            self._lock = _index_path(key).with_suffix(".lock")
        except CacheError:
            self._lock = None
        self.failed = False

    def start(self) -> None:
        """Fork the compiling child unless the library is indexed or another process compiles it."""
        if self._pid is not None or indexed_library(self.key) is not None:
            return
        if self._lock is None:
            self.failed = True  # no usable cache: stay on the virtual machine
            return
        try:
            self._lock.parent.mkdir(parents=True, exist_ok=True)
            if time.time() - self._lock.stat().st_mtime > STALE_LOCK_S:
                self._lock.unlink(missing_ok=True)
        except FileNotFoundError:
            pass
        except OSError:
            self.failed = True  # no writable cache: stay on the virtual machine
            return
        try:
            fd = os.open(self._lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return  # another process compiles it; library() sees the result
        except OSError:
            self.failed = True
            return
        os.close(fd)
        pid = os.fork()
        if pid == 0:  # the child: nothing of the parent's Python state is used beyond this call
            code = 1
            try:
                os.nice(COMPILE_NICENESS)
                remember_library(self.key, compiled_library(self.solver))
                code = 0
            finally:
                try:
                    self._lock.unlink()
                finally:
                    os._exit(code)
        self._pid = pid

    def running(self) -> bool:
        """Whether this process's compiling child is still running."""
        if self._pid is None or os.getpid() != self._owner:
            return False
        pid, status = os.waitpid(self._pid, os.WNOHANG)
        if pid == 0:
            return True
        self.failed = self.failed or status != 0
        self._pid = None
        return False

    def library(self) -> str | None:
        """The compiled library's path, once it is in the index."""
        self.running()
        return indexed_library(self.key)

    def wait(self) -> str | None:
        """Block until the library exists or no process compiles it any more; the library, if any."""
        if self._pid is not None and os.getpid() == self._owner:
            _, status = os.waitpid(self._pid, 0)
            self.failed = self.failed or status != 0
            self._pid = None
        while self._lock.exists() and indexed_library(self.key) is None:
            time.sleep(0.05)
        return indexed_library(self.key)
