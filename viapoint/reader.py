"""The one safe reader of the TOML, JSON and NPY that users and run folders hand to viapoint.

Each reader bounds what it reads before parsing or allocating it: the size
in bytes, the nesting depth, the digits of an integer, the elements of an
array (from the NPY header, before the data). What the parsers raise
(syntax errors, RecursionError, Python's integer digit limit) becomes
InvalidInput naming the file, line or key; file content is never quoted.
"""

from __future__ import annotations

import json
import os
import re
import tomllib
from pathlib import Path

import numpy as np

from viapoint import limits
from viapoint.errors import InvalidInput
from viapoint.limits import MAX_INTEGER_DIGITS, MAX_NESTING_DEPTH, limit_text, show

_INTEGER_BOUND = 10**MAX_INTEGER_DIGITS


class SyntaxProblem(InvalidInput):
    """The text is not TOML or JSON at all (rather than beyond a limit)."""


def check_size(size: int, where: str, limit: str) -> None:
    """Raise InvalidInput if ``size`` bytes exceed the limit named ``limit`` (see viapoint.limits)."""
    if size > getattr(limits, limit):
        raise InvalidInput(f"{where} holds {size} bytes, over the limit of {limit_text(limit)}")


def check_tree(data, where: str) -> None:
    """Raise InvalidInput, naming the key, for nesting beyond MAX_NESTING_DEPTH or an integer beyond
    MAX_INTEGER_DIGITS digits. Iterative, so that no depth can exhaust the stack."""
    stack = [(data, 0, "")]
    while stack:
        node, depth, key = stack.pop()
        if isinstance(node, (dict, list)):
            if depth >= MAX_NESTING_DEPTH:
                raise InvalidInput(
                    f"{where}: {_key(key)} nests deeper than the limit of {limit_text('MAX_NESTING_DEPTH')}"
                )
            items = node.items() if isinstance(node, dict) else enumerate(node)
            stack.extend((v, depth + 1, f"{key}.{k}" if key else str(k)) for k, v in items)
        elif isinstance(node, int) and not isinstance(node, bool) and not -_INTEGER_BOUND < node < _INTEGER_BOUND:
            raise InvalidInput(
                f"{where}: {_key(key)} is {show(node)}, over the limit of {limit_text('MAX_INTEGER_DIGITS')}"
            )


def _key(key: str) -> str:
    if not key:
        return "the value"
    parts = key.split(".")
    return f"key {'.'.join(parts[:4]) + ('...' if len(parts) > 4 else '')!r}"


def _check_json_text(text: str | bytes, where: str) -> None:
    """Raise InvalidInput for JSON text that nests deeper than MAX_NESTING_DEPTH or holds a number of more
    than MAX_INTEGER_DIGITS digits, found in the text with its strings left out (no Python loop, no tree)."""
    raw = text.encode("utf-8", "surrogatepass") if isinstance(text, str) else text
    bare = _STRING.sub(b"", raw)
    if _TOO_MANY_DIGITS in bare.translate(_DIGITS_AS_ONES):
        raise InvalidInput(f"{where} holds a number over the limit of {limit_text('MAX_INTEGER_DIGITS')}")
    brackets = bare.translate(None, _NOT_BRACKETS)
    for _ in range(MAX_NESTING_DEPTH):  # each pass removes the innermost level
        brackets, removed = _INNERMOST.subn(b"", brackets)
        if not removed:
            break
    if _INNERMOST.search(brackets):
        raise InvalidInput(f"{where} nests deeper than the limit of {limit_text('MAX_NESTING_DEPTH')}")


_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"')
_DIGITS_AS_ONES = bytes(ord("1") if ord("0") <= i <= ord("9") else ord(" ") for i in range(256))
_TOO_MANY_DIGITS = b"1" * (MAX_INTEGER_DIGITS + 1)
_NOT_BRACKETS = bytes(i for i in range(256) if i not in b"[]{}")
_INNERMOST = re.compile(rb"\[\]|\{\}")


def _parse(load, text: str | bytes, where: str, kind: str, syntax_errors):
    try:
        return load(text)
    except syntax_errors as exc:
        raise SyntaxProblem(f"{where} is not valid {kind}: {exc}") from None
    except RecursionError:
        raise InvalidInput(f"{where} nests deeper than the limit of {limit_text('MAX_NESTING_DEPTH')}") from None
    except ValueError as exc:  # Python's own digit limit (TOML), hit before check_tree sees the number
        if "digits" not in str(exc):
            raise SyntaxProblem(f"{where} is not valid {kind}: {exc}") from None
        raise InvalidInput(f"{where} holds an integer over the limit of {limit_text('MAX_INTEGER_DIGITS')}") from None


def parse_toml(text: str, where: str, limit: str = "MAX_CONFIG_BYTES") -> dict:
    """The table of TOML ``text``; raises InvalidInput (SyntaxProblem for bad syntax) naming ``where``."""
    check_size(len(text.encode("utf-8", "surrogatepass")), where, limit)
    data = _parse(tomllib.loads, text, where, "TOML", tomllib.TOMLDecodeError)
    check_tree(data, where)
    return data


def parse_toml_value(raw: str, where: str):
    """The value of TOML ``raw`` as the right side of ``key = raw`` (a ``--set`` value)."""
    check_size(len(raw.encode("utf-8", "surrogatepass")), where, "MAX_CONFIG_BYTES")
    value = _parse(tomllib.loads, f"v = {raw}", where, "TOML", tomllib.TOMLDecodeError)["v"]
    check_tree(value, where)
    return value


def parse_json(text: str | bytes, where: str, limit: str = "MAX_JSON_BYTES"):
    """The value of JSON ``text``; raises InvalidInput (SyntaxProblem for bad syntax) naming ``where``."""
    check_size(len(text), where, limit)
    _check_json_text(text, where)  # before parsing
    return _parse(json.loads, text, where, "JSON", (json.JSONDecodeError, UnicodeDecodeError))


def read_text(path: str | Path, what: str, limit: str, follow_links: bool = True) -> str:
    """The UTF-8 text of file ``path``, its size checked before it is read; errors name the file.

    ``follow_links`` false: a file inside a run, sweep or cache folder, read only if it is a regular file
    and no link (see :mod:`viapoint.io`).
    """
    from viapoint.io import open_regular

    path = Path(path)
    if follow_links and not path.is_file():
        raise InvalidInput(f"{what} not found: {path}")
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC) if follow_links else open_regular(path, what=what)
    except FileNotFoundError:
        raise InvalidInput(f"{what} not found: {path}") from None
    with os.fdopen(fd, "rb") as f:
        check_size(os.fstat(f.fileno()).st_size, str(path), limit)
        raw = f.read()
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InvalidInput(f"{path} is not a UTF-8 text file (byte {exc.start})") from None


def read_json(path: Path, what: str = "JSON file", limit: str = "MAX_JSON_BYTES", follow_links: bool = True):
    """The parsed JSON of file ``path`` (see :func:`read_text` and :func:`parse_json`)."""
    return parse_json(read_text(path, what, limit, follow_links), str(path), limit)


def npy_header(f, where: str) -> tuple[tuple[int, ...], np.dtype, int]:
    """(shape, dtype, data bytes) from the header of the NPY file open as ``f``, which is left at the data.

    Reading the header alone lets a caller refuse an array by its shape before numpy allocates it.
    """
    fmt = np.lib.format
    try:
        version = fmt.read_magic(f)
        if version == (1, 0):
            shape, _, dtype = fmt.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, _, dtype = fmt.read_array_header_2_0(f)
        else:
            raise ValueError(f"NPY format version {version[0]}.{version[1]} is not read here")
    except (ValueError, OSError, EOFError, SyntaxError):
        raise InvalidInput(f"{where}: not a numeric .npy array (its header is not one numpy reads)") from None
    count = 1
    for n in shape:
        count *= int(n)
    return tuple(int(n) for n in shape), dtype, count * dtype.itemsize
