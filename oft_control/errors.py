"""The library's exceptions: every message names the bad value and what would be valid."""

from __future__ import annotations


class OftError(Exception):
    """Base class of every error raised on purpose by oft_control.

    The message says what is wrong; optional attributes keep the structure for programs:
    ``where`` (the file, key or option it concerns; shown as a prefix), ``value`` (the bad
    value) and ``valid`` (what would be valid). Context is added with `located` (or
    ``add_note``), never by building a new exception from the text.
    """

    def __init__(self, message: str = "", *, where: str | None = None, value=None,
                 valid=None) -> None:
        super().__init__(message)
        self.message, self.where, self.value, self.valid = message, where, value, valid

    def __str__(self) -> str:
        return f"{self.where}: {self.message}" if self.where else self.message

    def located(self, where: str) -> "OftError":
        """Prefix `where` (e.g. the experiment file) to the location; returns self."""
        self.where = where if not self.where else f"{where}: {self.where}"
        return self

    def __reduce__(self):          # survives pickling to worker processes and Dask
        return (_rebuild, (type(self), self.message, self.where, self.valid))


def _rebuild(cls, message, where, valid):
    return cls(message, where=where, valid=valid)


class ConfigError(OftError, ValueError):
    """A user-supplied setting (gain, option, file entry) is out of its valid range or malformed."""


class RobotLoadError(OftError):
    """A robot specification could not be loaded or the model fails an integrity check."""


class InfeasibleTrajectoryError(OftError):
    """The desired trajectory needs more torque than the actuators can give."""


class ResultError(OftError):
    """A results folder is missing, corrupt, or must not be overwritten."""


class UsageError(OftError, TypeError):
    """A library object used in a way it does not support (a programming error)."""


class ViewerError(OftError):
    """The meshcat viewer (live server or HTML export) could not be started or fed."""


MAX_SEED = 2 ** 32 - 1
"""Every seed oft takes (``--seed`` of every command, ``[experiment] seed``, `oft tune`'s
sampler and Monte Carlo draws) lies in 0 … 2**32 − 1 (the range Optuna's samplers accept)."""


def check_seed(value, name: str = "seed") -> int:
    """`value` as a seed in 0 … `MAX_SEED`, or `ConfigError` naming `name` and the range."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_SEED:
        raise ConfigError(f"{name} = {value!r}: expected a whole number in 0 … 2**32 − 1 "
                          f"({MAX_SEED})", value=value, valid=(0, MAX_SEED))
    return value


def format_vector(values, unit: str = "", digits: int = 4) -> str:
    """Render a short vector as ``(a, b, c) unit`` for messages."""
    body = ", ".join(f"{float(v):.{digits}g}" for v in values)
    return f"({body}){' ' + unit if unit else ''}"


def format_number(value, digits: int = 4) -> str:
    """One number for a message with at most `digits` significant digits (``nan``, ``inf``
    kept); text that is not a number is shortened to 40 characters."""
    try:
        return f"{float(value):.{digits}g}"
    except (TypeError, ValueError, OverflowError):
        text = str(value)
        return text if len(text) <= 40 else text[:37] + "…"
