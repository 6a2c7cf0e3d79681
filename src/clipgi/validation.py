"""Input checks shared by every public function and constructor (clear errors that name the argument and say
what to fix, never a crash deep inside a kernel).

Every check raises :class:`ValueError` (a wrong *type* raises :class:`clipgi.errors.InputTypeError`, which is
both a TypeError and a ValueError), so ``except ValueError`` catches all bad input, and the command line turns
it into one line and exit code 2. The message starts with the argument's name, e.g.
``"Camera fov_deg must be in (0, 180), got 200.0"``. Pure NumPy: the scene model imports this module.
"""

from __future__ import annotations

import math
import numbers
import reprlib

import numpy as np

from .errors import InputTypeError

_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 60
_REPR.maxlist = _REPR.maxtuple = 6


def shown(value) -> str:
    """A short repr of ``value`` for a message (long lists and arrays cut, arrays by shape)."""
    if isinstance(value, np.ndarray) and value.size > 6:
        return f"an array of shape {value.shape}"
    return _REPR.repr(value)


def check_type(value, name: str, types, what: str):
    """``value`` itself when it is an instance of ``types``; else InputTypeError '{name} must be {what}'."""
    if not isinstance(value, types):
        raise InputTypeError(f"{name} must be {what}, got {type(value).__name__}")
    return value


def check_choice(value, name: str, choices) -> str:
    """``value`` when it is one of ``choices`` (strings), else ValueError listing them."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(str, choices))}, got {shown(value)}")
    return value


def _range_text(lo, hi, lo_open: bool, hi_open: bool) -> str:
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {lo:g}"
    return f"{'<' if hi_open else '<='} {hi:g}"


def check_number(value, name: str, *, lo=None, hi=None, lo_open: bool = False, hi_open: bool = False,
                 finite: bool = True) -> float:
    """A real number (not NaN; finite unless ``finite=False``) in the given range, as a float."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.ndarray)) \
            or (isinstance(value, np.ndarray) and value.shape != ()):
        raise ValueError(f"{name} must be a number, got {shown(value)}")
    v = float(value)
    if math.isnan(v) or (finite and math.isinf(v)):
        raise ValueError(f"{name} must be a finite number, got {v}")
    bad = ((lo is not None and (v < lo or (lo_open and v == lo)))
           or (hi is not None and (v > hi or (hi_open and v == hi))))
    if bad:
        raise ValueError(f"{name} must be {_range_text(lo, hi, lo_open, hi_open)}, got {shown(value)}")
    return v


def check_int(value, name: str, *, lo=None, hi=None) -> int:
    """An integer (a Python / NumPy int, or a float with an integral value) in [lo, hi], as an int."""
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be an integer, got {value!r}")  # noqa: TRY004 - bad input is a ValueError
    if isinstance(value, numbers.Integral):
        v = int(value)
    elif isinstance(value, numbers.Real) and math.isfinite(float(value)) and float(value) == round(float(value)):
        v = round(float(value))
    else:
        raise ValueError(f"{name} must be an integer, got {shown(value)}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ValueError(f"{name} must be an integer {_range_text(lo, hi, False, False)}, got {v}")
    return v


def check_array(value, name: str, shape: tuple, *, dtype=np.float64, finite: bool = True) -> np.ndarray:
    """``value`` as a contiguous array of ``dtype`` whose shape matches ``shape`` (None = any length); finite
    when ``finite``. ``shape`` is written in the message as e.g. (N, 3)."""
    try:
        a = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric array of shape {_shape_text(shape)}, got {shown(value)}") from None
    if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
        raise ValueError(f"{name} must have shape {_shape_text(shape)}, got {a.shape}")
    if finite and a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or Inf")
    return np.ascontiguousarray(a)


def _shape_text(shape) -> str:
    letters = iter("NMKLJ")
    parts = [str(s) if s is not None else next(letters) for s in shape]
    return "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"


def check_vector(value, name: str, size: int = 3, *, nonzero: bool = False) -> np.ndarray:
    """``size`` finite numbers as a float64 (size,) array; ``nonzero``: not the zero vector."""
    try:
        a = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.size != size:
        raise ValueError(f"{name} must be {size} numbers, got {shown(value)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be {size} finite numbers, got {shown(value)}")
    if nonzero and float(np.dot(a, a)) < 1e-24:
        raise ValueError(f"{name} must not be the zero vector")
    return a


def check_rgb(value, name: str, *, hi: float | None = None, nonnegative: bool = True) -> tuple[float, float, float]:
    """A colour given as one number or 3 (r, g, b): finite, >= 0 (unless not ``nonnegative``), <= ``hi``."""
    try:
        a = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.size == 1:
        a = np.repeat(a, 3)
    if a.size != 3:
        raise ValueError(f"{name} must be a number or 3 numbers (r, g, b), got {shown(value)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {shown(value)}")
    if nonnegative and np.any(a < 0):
        raise ValueError(f"{name} must be >= 0, got {shown(value)}")
    if hi is not None and np.any(a > hi):
        raise ValueError(f"{name} must be <= {hi:g}, got {shown(value)}")
    return (float(a[0]), float(a[1]), float(a[2]))


def check_points_directions(points, directions, names=("points", "normals")) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) finite float64 points and (N, 3) finite non-zero directions, contiguous; ValueError otherwise.
    ``names`` are the argument names used in the messages."""
    p_name, d_name = names
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{p_name} must be a numeric array of shape (N, 3), got {shown(points)}") from None
    try:
        d = np.asarray(directions, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{d_name} must be a numeric array of shape (N, 3), got {shown(directions)}") from None
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{p_name} must have shape (N, 3), got {p.shape}")
    if d.shape != p.shape:
        raise ValueError(f"{d_name} must have the same shape as {p_name} {p.shape}, got {d.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{p_name} contain NaN or Inf")
    if not np.all(np.isfinite(d)):
        raise ValueError(f"{d_name} contain NaN or Inf")
    if np.any(np.einsum("ij,ij->i", d, d) < 1e-24):  # |d| < 1e-12, without norm's slower reduction
        raise ValueError(f"{d_name} contain a zero vector")
    return np.ascontiguousarray(p), np.ascontiguousarray(d)
