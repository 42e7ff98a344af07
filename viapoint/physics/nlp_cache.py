"""Compiled NLPs on disk: each distinct C source is compiled once and reused by every process."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from viapoint.errors import PlanningError

#: Compiler flags for the NLP's C code (measured: -O1 compiles in 2-3 s; -O3 is no faster).
JIT_FLAGS = "-O1 -fPIC -shared"


def jit_cache_dir() -> Path:
    """Where compiled NLPs are kept: $VIAPOINT_CACHE, else ~/.cache/viapoint/jit."""
    root = os.environ.get("VIAPOINT_CACHE") or Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "viapoint"
    return Path(root) / "jit"


def compiled_library(solver) -> str:
    """Path of a shared library with ``solver``'s NLP functions, compiled once per distinct C source.

    casadi's code generator writes only into the working directory, so it
    runs inside a private temporary folder of the cache.
    """
    cache = jit_cache_dir()
    try:
        cache.mkdir(parents=True, exist_ok=True)
    except OSError:  # a read-only home: keep the cache for this machine's session only
        cache = Path(tempfile.gettempdir()) / "viapoint-jit"
        cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=cache) as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            solver.generate_dependencies("nlp.c")
        finally:
            os.chdir(cwd)
        source = Path(tmp, "nlp.c").read_bytes()
        digest = hashlib.sha256(source + JIT_FLAGS.encode()).hexdigest()[:20]
        library = cache / f"nlp_{digest}.so"
        if not library.is_file():
            compiler = shutil.which("gcc") or shutil.which("cc")
            built = Path(tmp, "nlp.so")
            result = subprocess.run(
                [compiler, *JIT_FLAGS.split(), Path(tmp, "nlp.c"), "-o", built], capture_output=True, text=True
            )
            if result.returncode != 0:
                raise PlanningError(f"compiling the NLP failed: {result.stderr[-500:]}", status="compile_failed")
            os.replace(built, library)  # atomic: a concurrent process sees all or nothing
    return str(library)


# -- an index from a structure's description to its library -----------------------------------
# Generating an NLP's C code only to hash it costs about 0.1 s per structure, every process.
# The index maps a digest of everything the code is generated from (the caller's key) to the
# library compiled from that code, so later processes load it without generating anything.
def _index_path(key: str) -> Path:
    return jit_cache_dir() / "index" / f"{key}.txt"


def indexed_library(key: str) -> str | None:
    """The library remembered under ``key`` by :func:`remember_library`, if it is still in the cache."""
    try:
        name = _index_path(key).read_text().strip()
    except (OSError, UnicodeDecodeError):
        return None
    if not (name.startswith("nlp_") and name.endswith(".so") and "/" not in name):
        return None  # a damaged index entry: rebuild
    for cache in (jit_cache_dir(), Path(tempfile.gettempdir()) / "viapoint-jit"):
        if (cache / name).is_file():
            return str(cache / name)
    return None


def remember_library(key: str, library: str) -> None:
    """Remember that ``key`` describes the code compiled into ``library`` (best effort)."""
    path = _index_path(key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(Path(library).name)
        os.replace(tmp, path)
    except OSError:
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
        self._lock = _index_path(key).with_suffix(".lock")
        self.failed = False

    def start(self) -> None:
        """Fork the compiling child unless the library is indexed or another process compiles it."""
        if self._pid is not None or indexed_library(self.key) is not None:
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
