"""File helpers: atomic writes (a crash never leaves a half-written result), link-safe reads, safe names, figures.

**Links.** viapoint never writes through a symbolic link: the folder a file
is written into must be a real folder (:func:`real_folder`), and so must
every folder between a sweep folder and its run folders; a file replaced
atomically, a lock and a file appended to must not be a link, nor any file
but a regular one (:func:`open_regular`). Files inside run and sweep folders
are read the same way (:func:`read_bytes`), so a name in a folder never
leads outside it. Folders above the one a user names (``--out``, a sweep
folder) are the user's choice and are followed. Parsing, with its size,
depth and digit limits, is :mod:`viapoint.reader`'s.
"""

from __future__ import annotations

import errno
import hashlib
import os
import re
import secrets
import stat
from pathlib import Path

from viapoint.errors import InvalidInput, UnsafePath

#: Characters a name made from a value (a source, a sweep's fields) may keep; others become "_".
_UNSAFE_CHARS = re.compile(r"[^A-Za-z0-9_.=-]+")
#: Longest such name [characters]: with a "-seedN" suffix it stays under the 255 bytes of a file name.
MAX_NAME = 200
_OPEN_FLAGS = os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK  # no FIFO may block an open


# -- names --------------------------------------------------------------------------
def safe_component(text: str, fallback: str = "run") -> str:
    """``text`` as one safe path component: characters outside ``[A-Za-z0-9_.=-]`` become "_", leading dots
    go (no "..", no hidden file), at most ``MAX_NAME`` characters (a long text keeps a hash of the whole);
    ``fallback`` if nothing is left."""
    name = _UNSAFE_CHARS.sub("_", str(text)).lstrip(".")
    if len(name) > MAX_NAME:
        name = name[: MAX_NAME - 17] + "-" + hashlib.sha256(str(text).encode()).hexdigest()[:16]
    return name or fallback


def check_component(name, what: str = "name") -> str:
    """``name`` if it is one plain path component (what :func:`safe_component` makes), else UnsafePath."""
    if not isinstance(name, str) or not name or safe_component(name, "") != name:
        shown = repr(name) if len(repr(name)) <= 80 else repr(name)[:77] + "..."
        raise UnsafePath(
            f"{what} {shown} is not a plain folder name (letters, digits, '_', '.', '=', '-', "
            "not starting with '.'); refusing to follow it"
        )
    return name


# -- folders ------------------------------------------------------------------------
def _lstat(path) -> os.stat_result | None:
    try:
        return os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):
        return None


def _refuse_link(path: Path, st: os.stat_result, what: str = "folder") -> None:
    if stat.S_ISLNK(st.st_mode):
        fix = "pass the folder it points to, or remove the link" if what == "folder" else "remove the link"
        raise UnsafePath(f"{path} is a symbolic link; viapoint does not write through links ({fix})")


def real_folder(path: Path, within: Path | None = None, create: bool = True) -> Path:
    """``path`` as a real folder, created if missing (unless ``create`` is false).

    Raises UnsafePath if ``path``, or any folder from ``within`` down to it,
    is a symbolic link or not a folder, or if ``path`` is not inside
    ``within``. Folders above ``within`` (default: above ``path``) are followed.
    With ``create`` false a missing folder ends the check (nothing below it exists).
    """
    path = Path(path)
    if within is None:
        chain = [path]
    else:
        within = Path(within)
        try:
            parts = path.relative_to(within).parts
        except ValueError:
            raise UnsafePath(f"{path} is not inside {within}") from None
        if ".." in parts:
            raise UnsafePath(f"{path} leads out of {within}")
        chain = [within] + [within.joinpath(*parts[: i + 1]) for i in range(len(parts))]
    if create:
        chain[0].parent.mkdir(parents=True, exist_ok=True)
    for p in chain:
        st = _lstat(p)
        if st is None:
            if not create:
                return path
            try:
                os.mkdir(p)
            except FileExistsError:  # made by another process meanwhile: checked below
                pass
            st = os.lstat(p)
        _refuse_link(p, st)
        if not stat.S_ISDIR(st.st_mode):
            raise UnsafePath(f"{p} is a file, not a folder")
    return path


# -- files --------------------------------------------------------------------------
def open_regular(
    path: Path, flags: int = os.O_RDONLY, mode: int = 0o644, what: str = "file", single_link: bool = False
) -> int:
    """A descriptor of ``path`` opened without following a link; UnsafePath naming it if it is a link or not a
    regular file, or (``single_link``, for a file written in place) if other names share its data.

    With ``os.O_CREAT`` a missing file is created; an existing one is never truncated here.
    """
    try:
        fd = os.open(path, flags | _OPEN_FLAGS, mode)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise UnsafePath(f"{what} {path} is a symbolic link; refusing to open it") from None
        if exc.errno == errno.EISDIR:
            raise UnsafePath(f"{what} {path} is a folder, not a regular file; refusing to use it") from None
        raise
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise UnsafePath(f"{what} {path} is not a regular file; refusing to use it")
        if single_link and st.st_nlink > 1:
            raise UnsafePath(
                f"{what} {path} has {st.st_nlink - 1} other hard link(s); writing it would change "
                "them too (copy it, or remove it)"
            )
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd


def read_bytes(path: Path, what: str = "file") -> bytes:
    """The bytes of a file inside a run, sweep or cache folder, never through a link (see the module docstring).

    Raises FileNotFoundError if it is missing, UnsafePath if it is a link or not a regular file.
    """
    with os.fdopen(open_regular(path, what=what), "rb") as f:
        return f.read()


def read_folder_text(path: Path, what: str = "file") -> str:
    """:func:`read_bytes` as UTF-8 text; InvalidInput naming the file if it is missing or not text."""
    try:
        raw = read_bytes(path, what)
    except FileNotFoundError:
        raise InvalidInput(f"{what} not found: {path}") from None
    try:
        return raw.decode()
    except UnicodeDecodeError:
        raise InvalidInput(f"{path} is not a text file") from None


#: The names of the temporary files this package's writes leave when killed before their rename, and
#: only these (a user's own ``.notes.tmp`` is not one): :func:`atomic_write_bytes`'s
#: ``.NAME.XXXXXXXX.tmp`` (8 hex digits) and a video being written, ``.STEM.partial.XXXXXXXX.SUFFIX``
#: (``tempfile.mkstemp``'s 8 random characters).
TEMPORARY_NAMES = (re.compile(r"\..+\.[0-9a-f]{8}\.tmp"), re.compile(r"\..+\.partial\.[a-z0-9_]{8}(\.\w+)?"))


def atomic_write_bytes(path: Path, data: bytes, durable: bool = True) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename.

    ``durable`` also flushes the data to the disk before the rename (results);
    caches that check what they read skip it (an fsync costs milliseconds).
    The folder must be a real one (:func:`real_folder`) and an existing
    ``path`` a regular file; both are used through a descriptor of the folder,
    so no link is followed.
    """
    path = Path(path)
    real_folder(path.parent)
    check_destination(path)
    folder = os.open(path.parent, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC)
    try:
        while True:
            tmp = f".{path.name}.{secrets.token_hex(4)}.tmp"
            try:
                fd = os.open(
                    tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600, dir_fd=folder
                )
                break
            except FileExistsError:
                continue
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                os.fchmod(f.fileno(), 0o644)  # results are for sharing, whatever the umask
                if durable:
                    f.flush()
                    os.fsync(f.fileno())
            os.replace(tmp, path.name, src_dir_fd=folder, dst_dir_fd=folder)
        except BaseException:
            try:
                os.unlink(tmp, dir_fd=folder)
            except FileNotFoundError:
                pass
            raise
    finally:
        os.close(folder)


def check_destination(path: Path) -> Path:
    """Raise UnsafePath if an existing ``path`` is a link or not a regular file (a file viapoint would replace)."""
    path = Path(path)
    st = _lstat(path)
    if st is not None:
        _refuse_link(path, st, "file")
        if not stat.S_ISREG(st.st_mode):
            raise UnsafePath(f"{path} is not a regular file; refusing to replace it")
    return path


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def pyplot():
    """matplotlib.pyplot on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path, dpi: int = 110) -> Path:
    """Write a matplotlib figure as PNG atomically and close it."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    pyplot().close(fig)
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)
