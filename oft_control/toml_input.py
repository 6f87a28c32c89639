"""The one reader of every TOML file oft_control reads (preset files, experiment files, the
files `oft tune` writes) and of other small input files whose bytes it hashes.

A file is read only if it is a regular file (a FIFO, a pipe, a device such as ``/dev/zero``
or a folder is refused at once, never read: opening uses ``O_NONBLOCK``, so even a FIFO
without a writer does not block), of at most `MAX_BYTES`, UTF-8 text, valid TOML, and nested
at most `MAX_DEPTH` tables/arrays deep. Every refusal is one `ConfigError` naming the file.
`is_number` and `is_finite_number` are the one check of a parsed value (TOML or JSON) being a
number. This module imports no numpy (the command line loads it at start).
"""

from __future__ import annotations

import math
import os
import re
import stat
import tomllib
from collections.abc import Iterable
from pathlib import Path

from .errors import ConfigError

MAX_BYTES = 4 * 1024 * 1024
"""Largest TOML (or hashed input) file read, bytes (a preset is ≈ 1 kB, an experiment ≈ 5 kB)."""
MAX_DEPTH = 32
"""Deepest nesting of tables and arrays accepted in a TOML document."""

_LONG_KEY = re.compile(r"(?<![A-Za-z0-9_\-\"'])(?:(?:[A-Za-z0-9_-]++|\"[^\"\n]*+\"|'[^'\n]*+')"
                       r"[ \t]*+\.[ \t]*+){256}")
"""A dotted key of more than 256 parts (tomllib's time grows with its square; the depth cap
refuses it anyway once parsed): refused before parsing."""
_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe (FIFO)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def read_regular_file(path: str | Path, what: str, limit: int = MAX_BYTES) -> bytes:
    """The bytes of the regular file `path` (a `what`: "preset file", "experiment file"), at
    most `limit` bytes; anything else raises one `ConfigError` naming the file."""
    path = Path(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except (OSError, ValueError) as exc:      # ValueError: a NUL byte in the path
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ConfigError(f"{what} {str(path)!r} cannot be read: {reason}", value=str(path)) \
            from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = next((name for test, name in _KINDS if test(mode)), "not a regular file")
            raise ConfigError(f"{what} {str(path)!r} is {kind}, not a regular file: give the "
                              f"path of a file (oft does not read pipes or devices)",
                              value=str(path))
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise ConfigError(f"{what} {str(path)!r} cannot be read: {exc.strerror or exc}",
                          value=str(path)) from None
    finally:
        os.close(fd)
    if size > limit:
        raise ConfigError(f"{what} {str(path)!r} is larger than {limit} bytes: not a file oft "
                          f"reads (a preset or experiment file is a few kB)", value=str(path))
    return b"".join(chunks)


def depth(document) -> int:
    """Nesting depth of tables and arrays of a parsed document (iterative: no recursion)."""
    deepest, stack = 0, [(document, 1)]
    while stack:
        value, level = stack.pop()
        children: Iterable[object]
        if isinstance(value, dict):
            children = value.values()
        elif isinstance(value, list):
            children = value
        else:
            continue
        deepest = max(deepest, level)
        if level <= MAX_DEPTH:
            stack.extend((child, level + 1) for child in children)
    return deepest


def parse_toml(text: str, where: str) -> dict:
    """The parsed document of TOML `text` (read from `where`), or one `ConfigError`."""
    if _LONG_KEY.search(text):
        raise ConfigError(f"a dotted key of more than 256 parts (tables nested deeper than "
                          f"{MAX_DEPTH} levels): not a file oft reads", where=where)
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", where=where) from None
    except RecursionError:
        raise ConfigError(f"tables or arrays nested deeper than {MAX_DEPTH} levels: not a "
                          f"file oft reads", where=where) from None
    if depth(document) > MAX_DEPTH:
        raise ConfigError(f"tables or arrays nested deeper than {MAX_DEPTH} levels: not a "
                          f"file oft reads", where=where)
    return document


def read_toml(path: str | Path, what: str) -> dict:
    """The parsed TOML document of a `what` file ("preset file", "experiment file"), or one
    `ConfigError` line: not a regular file, too large, not UTF-8 text, not valid TOML, or
    nested too deep."""
    data = read_regular_file(path, what)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"not a TOML text file (byte {exc.start} is not UTF-8)",
                          where=str(path)) from None
    return parse_toml(text, str(path))


def is_number(value) -> bool:
    """A parsed number: an int or a float, not a bool (TOML's and JSON's true and false are
    Python bools, which are ints)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def is_finite_number(value) -> bool:
    """`is_number` and finite as a float (a JSON integer beyond the float range is not)."""
    if not is_number(value):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False
