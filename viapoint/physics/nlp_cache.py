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
