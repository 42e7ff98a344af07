"""Executed primitives on disk, shared by every run of the same teaching trajectory, arm and criterion.

A primitive's plan and simulated result are a deterministic function of its
teaching-sample indices once the teaching samples, the compiled arm model,
the criterion, the planner settings and the code are fixed. The store keeps
each one in its own ``.npz`` file named by a SHA-256 over all of these plus
the indices, so seeds of one letter and the points of a sweep reuse each
other's plans. Entries are data (read with ``allow_pickle=False``), written
atomically (a temporary file and a rename), and checked on reading: a
damaged entry is ignored, recomputed and rewritten. Nothing is fsynced: an
entry torn by a power cut fails its MAC and is recomputed.

**Trust.** Each entry carries an HMAC-SHA256, under this user's cache key
(:mod:`viapoint.trust`, kept outside the store), of its context, its indices
and its numbers: an entry someone else wrote or rewrote, even with a
self-consistent checksum, fails it, is logged, never used, and is replaced.
The store's folder and its context folders must be real folders of this
user that group and others cannot write, and the store must be marked as
viapoint's (``.viapoint-cache``); an unsafe store is not used (a warning),
which changes no result. Clearing and eviction delete only the context
folders and entries viapoint names, in a marked store.

Each entry is about 4 kB per 0.3 s of movement (times, joint angles and pen
at every simulation step, in float64 so that cached equals recomputed bit
for bit); the default suite's 37 sources filled about 3.5 GB at a 2 ms step,
twice the steps of the current 4 ms. The store is bounded by
``STORE_CAP_BYTES``: at most once every ``EVICT_EVERY_S`` a run measures it
and deletes whole contexts, least recently used first, until it fits. A run
whose context is deleted under it only recomputes.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import hashlib
import hmac
import io
import json
import logging
import os
import re
import time
import zipfile
from pathlib import Path

import casadi
import mujoco
import numpy as np

from viapoint import trust
from viapoint.errors import CacheError, ViapointError
from viapoint.io import atomic_write_bytes

log = logging.getLogger("viapoint.store")

#: Format of an entry; a different one is never read (2: authenticated by the cache key).
FORMAT = 2
#: The store's bound [bytes]: least recently used contexts are deleted beyond it (4 GiB).
STORE_CAP_BYTES = 4 * 2**30
#: How often a run measures the store against its bound [s] (a scan of 16 GB takes about 2.5 s).
EVICT_EVERY_S = 3600.0
#: The file whose time says when the store was last measured.
STAMP = ".evicted"
#: Modules that compute a primitive (paths in the package). They and every viapoint module they
#: import, found from their import statements, decide its numbers: a change to any starts a new store.
_ROOTS = ("physics/planner.py", "physics/simulate.py", "learning/trial.py")
#: Names viapoint writes: context folders in the store, entries (and their temporaries) in a context.
_CONTEXT = re.compile(r"[0-9a-f]{24}")
_ENTRY = re.compile(r"\.?[0-9a-f]{32}\.npz(\.\w+\.tmp)?")


def default_store_dir() -> Path | None:
    """Where runs keep their primitives: ``$VIAPOINT_PRIMITIVE_CACHE`` if it names a folder, None if it is
    ``off``, else ``$VIAPOINT_CACHE/primitives`` (default ``~/.cache/viapoint/primitives``)."""
    chosen = os.environ.get("VIAPOINT_PRIMITIVE_CACHE", "").strip()
    if chosen.lower() in ("off", "0", "no", "false"):
        return None
    if chosen and chosen.lower() not in ("on", "1", "yes", "true"):
        return Path(chosen)
    cache_home = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    root = os.environ.get("VIAPOINT_CACHE") or cache_home / "viapoint"
    return Path(root) / "primitives"


@functools.cache
def sources() -> tuple[str, ...]:
    """``_ROOTS`` and the viapoint modules they import, directly or not (paths in the package, sorted)."""
    package = Path(__file__).resolve().parents[1]
    found, todo = set(), list(_ROOTS)
    while todo:
        name = todo.pop()
        if name in found:
            continue
        found.add(name)
        for node in ast.walk(ast.parse((package / name).read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                modules = [node.module]
            elif isinstance(node, ast.Import):
                modules = [a.name for a in node.names]
            else:
                continue
            for module in modules:
                if module.startswith("viapoint."):
                    path = Path(*module.split(".")[1:])
                    todo += [str(p) for p in (path.with_suffix(".py"), path / "__init__.py") if (package / p).is_file()]
    return tuple(sorted(found))


def code_digest() -> str:
    """SHA-256 of the :func:`sources` and of the casadi, MuJoCo and numpy versions."""
    root = Path(__file__).resolve().parents[1]
    # The ignore: casadi's stub omits __version__.
    versions = f"{casadi.__version__} {mujoco.__version__} {np.__version__}"  # type: ignore[attr-defined]
    h = hashlib.sha256(versions.encode())
    for name in sources():
        h.update((root / name).read_bytes())
    return h.hexdigest()


@dataclasses.dataclass
class StoreStats:
    """Lookups of one store: ``hits`` read back, ``misses`` absent, ``damaged`` unreadable or failing
    their MAC (recomputed)."""

    hits: int = 0
    misses: int = 0
    damaged: int = 0
    writes: int = 0

    @property
    def lookups(self) -> int:
        return self.hits + self.misses + self.damaged

    @property
    def hit_rate(self) -> float:
        return self.hits / self.lookups if self.lookups else float("nan")


class PrimitiveStore:
    """The on-disk primitives of one context (teaching trajectory, arm, criterion, planner settings).

    Args:
        root: the store's folder (see :func:`default_store_dir`).
        context: JSON-able description of everything but the indices that a
            primitive depends on; its digest names the context's subfolder.
    """

    def __init__(self, root: Path, context: dict):
        self.context = {"format": FORMAT, "code": code_digest(), **context}
        text = json.dumps(self.context, sort_keys=True)
        self.digest = hashlib.sha256(text.encode()).hexdigest()
        self.root = Path(root)
        self.folder = self.root / self.digest[:24]
        self.stats = StoreStats()
        self._warned = False
        try:
            self.usable = _open_root(self.root)
            if self.usable and os.path.lexists(self.folder):
                trust.check_own_folder(self.folder, "primitive store context")
            trust.cache_key(outside=(self.root,))
        except (CacheError, OSError) as exc:  # an unsafe store is not used; no result depends on it
            log.warning("not using the primitive store: %s", exc)
            self.usable = False
        if not self.usable:
            return
        try:  # a context's folder time is its last use, for eviction
            if self.folder.is_dir():
                os.utime(self.folder, follow_symlinks=False)
            if _due(self.root):
                evict(self.root, STORE_CAP_BYTES, keep=self.folder)
        except OSError:  # best effort, like every write to the store
            pass

    def _path(self, indices: tuple[int, ...]) -> Path:
        key = hashlib.sha256(f"{self.digest} {list(indices)}".encode()).hexdigest()[:32]
        return self.folder / f"{key}.npz"

    def load(self, indices: tuple[int, ...]):
        """The stored (t, q, pen, integral, cost, failed) of ``indices``, or None."""
        if not self.usable:
            self.stats.misses += 1
            return None
        path = self._path(indices)
        try:
            fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK)
        except FileNotFoundError:
            self.stats.misses += 1
            return None
        except OSError:
            return self._untrusted(path, "it is not a regular file")
        try:
            with os.fdopen(fd, "rb") as f:
                why = trust.own_file(os.fstat(f.fileno()))
                if why:
                    return self._untrusted(path, why)
                with np.load(f, allow_pickle=False) as npz:
                    arrays = {k: npz[k] for k in npz.files}
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile):
            return self._untrusted(path, "it is not a readable entry")
        try:
            entry = _check(arrays, indices, self.digest)
        except CacheError as exc:
            return self._untrusted(path, str(exc))
        if entry is None:
            return self._untrusted(path, "its MAC does not verify (damaged, or not written by this user's viapoint)")
        self.stats.hits += 1
        return entry

    def _untrusted(self, path: Path, why: str) -> None:
        """Count an entry that is not used (it is recomputed and replaced); warn of the first."""
        self.stats.damaged += 1
        if not self._warned:
            log.warning("ignoring stored primitive %s (%s): recomputing it; further ones are only counted", path, why)
            self._warned = True
        return None

    def save(self, indices: tuple[int, ...], t, q, pen, integral: float, cost: float, failed: str | None) -> None:
        """Write one entry atomically (best effort: a full or read-only disk only loses the cache)."""
        if not self.usable:
            return
        t, q, pen = (np.asarray(a, dtype=float) for a in (t, q, pen))
        values = np.concatenate([[integral, cost], t, q.ravel(), pen.ravel()])
        message = np.frombuffer(failed.encode(), dtype=np.uint8) if failed else np.zeros(0, dtype=np.uint8)
        head = np.asarray([FORMAT, len(t), len(message), *indices], dtype=np.int64)
        try:
            meta = np.concatenate([head, _checksum(head, values, message, self.digest)])
            arrays = {"meta": meta, "values": values}
            if failed:
                arrays["failed"] = message
            buf = io.BytesIO()
            np.savez(buf, **arrays)  # type: ignore[arg-type]  # numpy's stub: **arrays might hold allow_pickle
            try:
                os.mkdir(self.folder, 0o700)
            except FileExistsError:
                pass
            atomic_write_bytes(self._path(indices), buf.getvalue(), durable=False)
            self.stats.writes += 1
        except (OSError, ViapointError):
            pass


def _open_root(root: Path) -> bool:
    """Whether the store at ``root`` can be used: created (marked) if missing, else checked and claimed."""
    if not os.path.lexists(root):
        try:
            root.parent.mkdir(parents=True, exist_ok=True)
            os.mkdir(root, 0o700)
        except FileExistsError:
            pass
        except OSError:
            return False  # a read-only disk: no store, as before
    trust.check_own_folder(root, "primitive store")
    trust.claim_folder(root, "primitive store", ours)
    return True


def ours(name: str) -> bool:
    """Whether ``name`` at the top of a store is one viapoint writes (a context folder, the eviction stamp)."""
    return name == STAMP or _CONTEXT.fullmatch(name) is not None


def _checksum(head: np.ndarray, values: np.ndarray, message: np.ndarray, digest: str) -> np.ndarray:
    """HMAC-SHA256, under this user's cache key, of an entry's context and contents, as four int64 words."""
    parts = [digest.encode()]
    for a in (head, values, message):
        parts += [f"{a.dtype.str} {a.shape}".encode(), np.ascontiguousarray(a).tobytes()]
    return np.frombuffer(trust.mac("primitive", *parts), dtype=np.int64)


def _check(arrays: dict[str, np.ndarray], indices: tuple[int, ...], digest: str):
    """The entry's (t, q, pen, integral, cost, failed) if it is whole, belongs to ``indices`` of the context
    ``digest`` and its MAC verifies, else None.

    An entry holds two arrays (each array costs a header parse on reading):
    ``meta`` (int64: format, samples n, bytes of the failure message, the
    indices, then the MAC in four words) and ``values`` (float64:
    integral, cost, t (n), q (n, 2), pen (n, 2)); a failed primitive's
    message is a third, ``failed`` (UTF-8 bytes).
    """
    meta, values = arrays.get("meta"), arrays.get("values")
    if meta is None or values is None or meta.dtype != np.int64 or values.dtype != np.float64 or meta.ndim != 1:
        return None
    if len(meta) != 3 + len(indices) + 4 or meta[0] != FORMAT or tuple(int(k) for k in meta[3:-4]) != tuple(indices):
        return None
    n, length = int(meta[1]), int(meta[2])
    message = arrays.get("failed", np.zeros(0, dtype=np.uint8))
    if set(arrays) != ({"meta", "values", "failed"} if length else {"meta", "values"}):
        return None
    if message.dtype != np.uint8 or message.shape != (length,) or n < 2 or values.shape != (2 + 5 * n,):
        return None
    if not hmac.compare_digest(meta[-4:].tobytes(), _checksum(meta[:-4], values, message, digest).tobytes()):
        return None
    try:
        failed = message.tobytes().decode() or None
    except UnicodeDecodeError:
        return None
    t = values[2 : 2 + n]
    q = values[2 + n : 2 + 3 * n].reshape(n, 2)
    pen = values[2 + 3 * n :].reshape(n, 2)
    return t, q, pen, float(values[0]), float(values[1]), failed


def _due(root: Path) -> bool:
    """Whether the store was last measured ``EVICT_EVERY_S`` or more ago (and mark it measured now)."""
    stamp = root / STAMP
    try:
        if time.time() - os.lstat(stamp).st_mtime < EVICT_EVERY_S:
            return False
    except FileNotFoundError:
        if not root.is_dir():
            return False
    fd = os.open(stamp, os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK, 0o644)
    try:
        os.utime(fd)
    finally:
        os.close(fd)
    return True


def _entries(folder: str) -> list[os.DirEntry]:
    """The entries of a context folder that viapoint wrote (regular files named as it names them)."""
    return [f for f in os.scandir(folder) if _ENTRY.fullmatch(f.name) and f.is_file(follow_symlinks=False)]


def usage(root: Path) -> list[tuple[Path, float, int, int]]:
    """(folder, last use, entries, bytes) of every context in the store at ``root``, least recently used first.

    Only what viapoint names counts: context folders of 24 hex digits, entries of 32.
    """
    out = []
    for d in os.scandir(root):
        if _CONTEXT.fullmatch(d.name) and d.is_dir(follow_symlinks=False):
            sizes = [f.stat(follow_symlinks=False).st_size for f in _entries(d.path)]
            out.append((Path(d.path), d.stat(follow_symlinks=False).st_mtime, len(sizes), sum(sizes)))
    return sorted(out, key=lambda u: u[1])


def _remove_context(folder: Path) -> None:
    """Delete a context's entries, then the folder if nothing else is in it (nothing else is viapoint's)."""
    for f in _entries(str(folder)):
        try:
            os.unlink(f.path)
        except FileNotFoundError:
            pass
    try:
        os.rmdir(folder)
    except OSError:
        pass


def evict(root: Path, cap_bytes: int, keep: Path | None = None) -> list[Path]:
    """Delete least recently used contexts (but ``keep``) until the store at ``root`` fits ``cap_bytes``."""
    contexts = usage(root)
    total = sum(u[3] for u in contexts)
    removed = []
    for folder, _, _, size in contexts:
        if total <= cap_bytes:
            break
        if keep is not None and folder == Path(keep):
            continue
        _remove_context(folder)
        total -= size
        removed.append(folder)
    return removed


def clear(root: Path) -> list[tuple[Path, float, int, int]]:
    """Delete every context of the store at ``root`` (its :func:`usage` before); CacheError, deleting nothing,
    unless ``root`` is a folder of this user marked as viapoint's store."""
    check_clearable(root)
    contexts = usage(root)
    evict(root, 0)
    return contexts


def check_clearable(root: Path) -> Path:
    """Raise CacheError unless :func:`clear` may empty ``root`` (see there)."""
    trust.check_own_folder(root, "primitive store")
    return trust.check_marked(root, "primitive store")
