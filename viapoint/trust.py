"""What viapoint trusts on disk: its caches are believed only when this user's key vouches for them.

**The key.** Every cache entry (a stored primitive, a compiled NLP library,
an index entry) carries an HMAC-SHA256 made with a per-user secret key:
``$VIAPOINT_CACHE_KEY_FILE``, else ``$XDG_CONFIG_HOME/viapoint/cache.key``
(``~/.config/viapoint/cache.key``). It is created on first use (32 random
bytes as hex, mode 0600, by a link that never replaces an existing key) and
must be a regular file of this user that nobody else can read or write, in a
folder nobody else can write; it is never written into a cache or run
folder. An entry whose MAC does not verify was damaged or not written by
this user's viapoint: it is ignored and replaced, and a library is never
loaded. Sharing a cache therefore needs the same key: Ray workers of one
user on a shared filesystem read the same key file from the shared home (a
worker with another home, or another key, recomputes instead of trusting).

**Folders.** A cache folder must be a real folder of this user that group
and others cannot write (:func:`check_own_folder`), and marked as viapoint's
by a ``.viapoint-cache`` file (:func:`claim_folder`). Clearing and eviction
delete only entries whose names viapoint makes, in marked folders.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import stat
from collections.abc import Callable
from pathlib import Path

from viapoint.errors import CacheError

KEY_ENV = "VIAPOINT_CACHE_KEY_FILE"
KEY_BYTES = 32
#: The file that marks a folder as a viapoint cache.
MARKER = ".viapoint-cache"
_KEYS: dict[str, bytes] = {}


# -- folders ------------------------------------------------------------------------
def check_own_folder(path: Path, what: str, private: bool = False) -> Path:
    """Raise CacheError unless ``path`` is a directory (not a link) of this user that others cannot write.

    ``private``: also unreadable by others (mode 0700), as a folder in a shared temp folder must be.
    """
    try:
        st = os.lstat(path)
    except OSError as exc:
        raise CacheError(f"{what} {path} is not usable: {exc.strerror}") from None
    if not stat.S_ISDIR(st.st_mode):
        raise CacheError(f"{what} {path} is not a directory (a link or a file); refusing to use it")
    if st.st_uid != os.geteuid():
        raise CacheError(
            f"{what} {path} belongs to user id {st.st_uid}, not to this user ({os.geteuid()}); refusing to trust it"
        )
    mode = stat.S_IMODE(st.st_mode)
    if mode & (0o077 if private else 0o022):
        need, fix = ("0700", "700") if private else ("writable by its owner only", "go-w")
        raise CacheError(f"{what} {path} has mode {mode:04o}; it must be {need} (chmod {fix} {path}, or remove it)")
    return Path(path)


def own_file(st: os.stat_result) -> str | None:
    """Why a file (its ``fstat``) must not be trusted, or None: a regular file of this user others cannot write."""
    if not stat.S_ISREG(st.st_mode):
        return "it is not a regular file"
    if st.st_uid != os.geteuid():
        return f"it belongs to user id {st.st_uid}"
    if st.st_mode & 0o022:
        return f"group or others may write it (mode {stat.S_IMODE(st.st_mode):04o})"
    return None


def is_marked(folder: Path) -> bool:
    try:
        return stat.S_ISREG(os.lstat(Path(folder) / MARKER).st_mode)
    except FileNotFoundError:
        return False


def claim_folder(folder: Path, what: str, ours: Callable[[str], bool]) -> Path:
    """Mark ``folder`` as viapoint's cache, or check that it is: a marked folder, or one whose entries are all
    ``ours`` (names viapoint makes; an empty or just-created folder) and then gets the marker.

    Raises CacheError naming the folder if it holds anything else and no marker: it is not viapoint's.
    """
    folder = Path(folder)
    if is_marked(folder):
        return folder
    foreign = sorted(name for name in os.listdir(folder) if name != MARKER and not ours(name))
    if foreign:
        raise CacheError(
            f"{what} {folder} holds files viapoint did not write (e.g. {foreign[0]!r}) and no "
            f"{MARKER} marker; refusing to use or clear it: choose an empty or new folder"
        )
    fd = os.open(folder / MARKER, os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    with os.fdopen(fd, "w") as f:
        f.write(f"viapoint {what}: viapoint may delete the entries it wrote here\n")
    return folder


def check_marked(folder: Path, what: str) -> Path:
    """Raise CacheError unless ``folder`` carries viapoint's marker (before clearing it)."""
    if not is_marked(folder):
        raise CacheError(
            f"{what} {folder} has no {MARKER} marker: viapoint did not create it, so it clears "
            "nothing there (delete its contents yourself if they are viapoint's)"
        )
    return Path(folder)


# -- the key ------------------------------------------------------------------------
def key_path() -> Path:
    """Where the cache key lives (see the module docstring)."""
    chosen = os.environ.get(KEY_ENV, "").strip()
    if chosen:
        return Path(chosen).absolute()
    base = os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config"
    return Path(base).absolute() / "viapoint" / "cache.key"


def cache_key(outside: tuple[Path, ...] = ()) -> bytes:
    """This user's cache key, created on first use; CacheError if it is unsafe or lies inside ``outside``
    (the cache folders it vouches for)."""
    path = key_path()
    for folder in outside:
        try:
            path.resolve().relative_to(Path(folder).resolve())
        except ValueError:
            continue
        raise CacheError(
            f"the cache key {path} lies inside the cache {folder}; it must live outside it (set {KEY_ENV} elsewhere)"
        )
    key = _KEYS.get(str(path))
    if key is None:
        key = _KEYS[str(path)] = _load_key(path)
    return key


def _load_key(path: Path) -> bytes:
    folder = path.parent
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.mkdir(folder, 0o700)
        except FileExistsError:
            pass
    except OSError as exc:
        raise CacheError(f"cannot create the folder of the cache key {path}: {exc.strerror}") from None
    check_own_folder(folder, "cache key folder")
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK)
    except FileNotFoundError:
        _create_key(path)
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK)
    except OSError as exc:
        raise CacheError(
            f"cache key {path} cannot be opened ({exc.strerror}); it must be a regular file, not a link"
        ) from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode) or st.st_uid != os.geteuid():
            raise CacheError(f"cache key {path} is not a regular file of this user; refusing to use it")
        if st.st_mode & 0o077:
            raise CacheError(
                f"cache key {path} has mode {stat.S_IMODE(st.st_mode):04o}; it must be 0600 (chmod 600 {path})"
            )
        text = f.read(4 * KEY_BYTES)
    try:
        key = bytes.fromhex(text.decode().strip())
    except (UnicodeDecodeError, ValueError):
        key = b""
    if len(key) != KEY_BYTES:
        raise CacheError(
            f"cache key {path} is damaged (not {2 * KEY_BYTES} hex digits); delete it to make a new "
            "one (every cache entry is then computed again)"
        )
    return key


def _create_key(path: Path) -> None:
    """Write a new key beside ``path`` and link it into place: an existing key (another process's) is kept."""
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
    try:
        with os.fdopen(fd, "w") as f:
            os.fchmod(f.fileno(), 0o600)
            f.write(secrets.token_hex(KEY_BYTES) + "\n")
            f.flush()
            os.fsync(f.fileno())
        try:
            os.link(tmp, path)
        except FileExistsError:
            pass
    finally:
        os.unlink(tmp)


def mac(purpose: str, *parts: bytes, outside: tuple[Path, ...] = ()) -> bytes:
    """HMAC-SHA256 with this user's key over ``purpose`` and ``parts`` (each length-prefixed, so no two
    different lists of parts give the same message)."""
    h = hmac.new(cache_key(outside), purpose.encode() + b"\0", hashlib.sha256)
    for part in parts:
        h.update(len(part).to_bytes(8, "little"))
        h.update(part)
    return h.digest()


def verify(tag: bytes, purpose: str, *parts: bytes, outside: tuple[Path, ...] = ()) -> bool:
    return hmac.compare_digest(tag, mac(purpose, *parts, outside=outside))
