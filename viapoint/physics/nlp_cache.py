"""Compiled NLPs on disk: each distinct C source is compiled once and reused by every process.

The cache folder is ``$VIAPOINT_CACHE/jit``, else ``$XDG_CACHE_HOME/viapoint/jit``
(``~/.cache/viapoint/jit``). It holds

* ``nlp_<digest>.so``: a compiled library, named by the SHA-256 of its C
  source and compiler flags;
* ``nlp_<digest>.so.mac``: the HMAC-SHA256 of that library's name and bytes
  under this user's cache key (:mod:`viapoint.trust`), written after the
  library was moved into place by an atomic rename;
* ``index/<key>.auth``: which library a structure's description compiles to,
  with its own HMAC;
* ``build-*/``: a compile in progress (casadi writes its C code there);
* ``.viapoint-cache``: the marker that makes the folder viapoint's.

**Trust.** A library is handed to casadi (which dlopens it) only after its
bytes were read and its MAC verified with the key, which lives outside the
cache: a library that is truncated, altered, planted (even with a matching
SHA-256), a link, owned by another user or writable by others is compiled
again and replaced, never loaded. Besides, a folder owned by another user,
writable by group or others, or holding files that are not viapoint's
without the marker is refused (:class:`CacheError`), so nobody else can
swap a library between its check and its loading.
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
import hmac
import logging
import os
import re
import shutil
import stat
import subprocess
import tempfile
import time
from pathlib import Path

from viapoint import trust
from viapoint.errors import CacheError, PlanningError, ViapointError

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
#: The MAC beside each library.
CHECKSUM_SUFFIX = ".mac"
#: The plain checksums of earlier versions: removed with their library, never trusted.
LEGACY_SUFFIX = ".sha256"
BUILD_PREFIX = "build-"
#: Build folders of earlier versions (``tempfile.TemporaryDirectory``'s names).
LEGACY_BUILD_PREFIX = "tmp"
INDEX = "index"
INDEX_SUFFIX = ".auth"
#: The names viapoint writes into the cache folder: only these are ever deleted.
_LIBRARY = re.compile(r"nlp_\w+\.so")
_OURS = re.compile(r"nlp_\w+\.so(\.mac|\.sha256)?|index|(build-|tmp)\w+|\.probe-\w+")


# -- the folder ---------------------------------------------------------------------
def jit_cache_dir() -> Path:
    """Where compiled NLPs are kept: $VIAPOINT_CACHE/jit, else $XDG_CACHE_HOME/viapoint/jit (~/.cache)."""
    home = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "viapoint"
    root = os.environ.get("VIAPOINT_CACHE") or home
    return Path(root).absolute() / "jit"  # casadi loads the library by this path, whatever the working folder


def fallback_cache_dir() -> Path:
    """The per-user cache under the system temp folder, used when the home cache is not writable."""
    return Path(tempfile.gettempdir()) / f"viapoint-jit-{os.geteuid()}"


def ours(name: str) -> bool:
    """Whether ``name`` in a cache folder is one viapoint writes (a library, its MAC, the index, a build)."""
    return _OURS.fullmatch(name) is not None


def check_folder(path: Path, private: bool) -> Path:
    """Raise CacheError unless ``path`` is a directory (not a link) of this user that others cannot write
    (``private``: mode 0700), and viapoint's (:func:`viapoint.trust.claim_folder`)."""
    trust.check_own_folder(path, "NLP cache", private)
    return trust.claim_folder(path, "NLP cache", ours)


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
        raise CacheError(
            f"neither the NLP cache {path} nor the fallback {fallback} can be created: {exc.strerror}"
        ) from None
    check_folder(fallback, private=True)
    log.warning("NLP cache %s is not writable; using the private fallback %s", path, fallback)
    return fallback


# -- libraries --------------------------------------------------------------------
def checksum_path(library: Path) -> Path:
    return library.with_name(library.name + CHECKSUM_SUFFIX)


def _outside(library: Path) -> tuple[Path, ...]:
    return (Path(library).parent,)


def library_mac(library: Path, data: bytes) -> str:
    """The MAC (hex) of a library's name and bytes under this user's key."""
    return trust.mac("nlp library", library.name.encode(), data, outside=_outside(library)).hex()


def _read_own(path: Path) -> tuple[bytes | None, str | None]:
    """(bytes, None) of a regular file of this user that others cannot write, read without following a link,
    or (None, why not)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK)
    except FileNotFoundError:
        return None, "it does not exist"
    except OSError:
        return None, "it is not a regular file"
    with os.fdopen(fd, "rb") as f:
        why = trust.own_file(os.fstat(f.fileno()))
        return (None, why) if why else (f.read(), None)


def defect(library: Path) -> str | None:
    """Why ``library`` must not be loaded, or None when it is a regular file of this user, others cannot write
    it, and its MAC verifies under this user's key."""
    library = Path(library)
    data, why = _read_own(library)
    if why:
        return why
    assert data is not None, "_read_own gives bytes or why not"
    expected, why = _read_own(checksum_path(library))
    if why:
        return "it has no readable checksum"
    assert expected is not None, "_read_own gives bytes or why not"
    try:
        actual = library_mac(library, data)
    except CacheError as exc:
        return f"the cache key is unusable: {exc}"
    if not hmac.compare_digest(expected.strip(), actual.encode()):
        return "its bytes do not match its checksum"  # the MAC: damaged, or not written with this key
    return None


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
    result = subprocess.run(
        [compiler, *JIT_FLAGS.split(), "nlp.c", "-o", "nlp.so"], cwd=build, capture_output=True, text=True
    )
    if result.returncode != 0:
        raise PlanningError(f"compiling the NLP failed: {result.stderr[-500:]}", status="compile_failed")
    os.chmod(built, 0o755)  # whatever the umask: a library others may write is never loaded
    check = build / "nlp.so.mac"
    check.write_text(library_mac(library, built.read_bytes()) + "\n")
    os.chmod(check, 0o644)
    # Library first, MAC second, each by an atomic rename: a reader sees whole files only,
    # and one that sees a new library beside an old MAC compiles again rather than loading it.
    os.replace(built, library)
    os.replace(check, checksum_path(library))


# -- housekeeping -------------------------------------------------------------------
def _is_build(path: Path) -> bool:
    """Whether ``path`` is a build folder: a build name holding only the files a compile writes (``nlp.*``)."""
    try:
        return all(name.startswith("nlp.") for name in os.listdir(path))
    except OSError:
        return False


def remove_stale_builds(cache: Path, older_than_s: float = STALE_BUILD_S) -> list[Path]:
    """Delete build folders and temporary files older than ``older_than_s`` (left by killed compiles)."""
    now, removed = time.time(), []
    for p in Path(cache).iterdir():
        if not ours(p.name):
            continue
        try:
            st = os.lstat(p)
        except FileNotFoundError:
            continue
        if now - st.st_mtime < older_than_s:
            continue
        if stat.S_ISDIR(st.st_mode) and p.name.startswith((BUILD_PREFIX, LEGACY_BUILD_PREFIX)) and _is_build(p):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
        elif stat.S_ISREG(st.st_mode) and p.name.startswith(".probe-"):
            p.unlink(missing_ok=True)
            removed.append(p)
    return removed


def _entries(cache: Path) -> list[tuple[Path, os.stat_result]]:
    """The libraries of a cache folder (regular files named as viapoint names them) and their lstat."""
    out = []
    for p in Path(cache).glob(LIBRARY_GLOB):
        try:
            st = os.lstat(p)
        except FileNotFoundError:
            continue
        if _LIBRARY.fullmatch(p.name) and not stat.S_ISDIR(st.st_mode):
            out.append((p, st))
    return out


def _sidecars(library: Path) -> tuple[Path, Path]:
    return checksum_path(library), library.with_name(library.name + LEGACY_SUFFIX)


def evict(cache: Path, cap_bytes: int, keep: Path | None = None) -> list[Path]:
    """Delete least recently used libraries (and their MACs) until the folder's libraries fit ``cap_bytes``."""
    libraries = sorted(_entries(cache), key=lambda e: e[1].st_mtime)
    for suffix in (CHECKSUM_SUFFIX, LEGACY_SUFFIX):  # a MAC or checksum without its library
        for check in Path(cache).glob(LIBRARY_GLOB + suffix):
            library = check.with_name(check.name[: -len(suffix)])
            if ours(check.name) and not os.path.lexists(library):
                check.unlink(missing_ok=True)
    total = sum(st.st_size for _, st in libraries)
    removed = []
    for path, st in libraries:
        if total <= cap_bytes:
            break
        if keep is not None and path == keep:
            continue
        path.unlink(missing_ok=True)
        for sidecar in _sidecars(path):
            sidecar.unlink(missing_ok=True)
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
    builds = [
        p
        for p in cache.iterdir()
        if ours(p.name) and p.name.startswith((BUILD_PREFIX, LEGACY_BUILD_PREFIX)) and p.is_dir() and not p.is_symlink()
    ]
    return CacheInfo(
        cache,
        len(libraries),
        sum(defect(p) is None for p, _ in libraries),
        sum(st.st_size for _, st in libraries),
        CACHE_CAP_BYTES,
        len(builds),
    )


def clear() -> tuple[Path, int, int]:
    """Delete every library, MAC and stale build folder: (folder, files removed, bytes freed).

    Only what viapoint writes goes (names it makes, in a folder it marked); build folders younger
    than ``STALE_BUILD_S`` belong to compiles running now and are left alone.
    """
    cache = cache_folder()
    trust.check_marked(cache, "NLP cache")
    files, freed = 0, 0
    doomed = [p for p, _ in _entries(cache)]
    doomed += [
        p for suffix in (CHECKSUM_SUFFIX, LEGACY_SUFFIX) for p in cache.glob(LIBRARY_GLOB + suffix) if ours(p.name)
    ]
    for p in doomed:
        try:
            st = os.lstat(p)
            if stat.S_ISDIR(st.st_mode):
                continue
            p.unlink()
            freed += st.st_size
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
    return cache_folder() / INDEX / f"{key}{INDEX_SUFFIX}"


def _index_mac(path: Path, key: str, name: str) -> str:
    return trust.mac("nlp index", key.encode(), name.encode(), outside=(path.parent.parent,)).hex()


def indexed_library(key: str) -> str | None:
    """The library remembered under ``key`` by :func:`remember_library`, if its entry's MAC verifies and the
    library is still in the cache and passes the same checks as :func:`compiled_library` (its MAC, its owner):
    else None, and the caller generates and compiles the code again."""
    try:
        path = _index_path(key)
        data, why = _read_own(path)
        if why:
            return None
        assert data is not None, "_read_own gives bytes or why not"
        name, tag = data.decode().split()
        if not (_LIBRARY.fullmatch(name) and hmac.compare_digest(tag, _index_mac(path, key, name))):
            return None  # a damaged or forged index entry: rebuild
    except (OSError, UnicodeDecodeError, ValueError, CacheError):
        return None
    library = path.parent.parent / name
    if defect(library) is not None:
        return None
    os.utime(library)  # least recently used goes first
    return str(library)


def remember_library(key: str, library: str) -> None:
    """Remember that ``key`` describes the code compiled into ``library`` (best effort)."""
    from viapoint.io import atomic_write_bytes

    try:
        path = _index_path(key)
        try:
            os.mkdir(path.parent, 0o700)
        except FileExistsError:
            pass
        name = Path(library).name
        atomic_write_bytes(path, f"{name} {_index_mac(path, key, name)}\n".encode(), durable=False)
    except (OSError, ViapointError):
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
        self._pid: int | None = None
        self._owner = os.getpid()
        self._lock: Path | None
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
            self._lock.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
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
        while self._lock is not None and self._lock.exists() and indexed_library(self.key) is None:
            time.sleep(0.05)
        return indexed_library(self.key)
