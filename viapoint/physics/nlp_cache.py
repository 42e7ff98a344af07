"""Compiled NLPs on disk: each distinct C source is compiled once and reused by every process."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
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
