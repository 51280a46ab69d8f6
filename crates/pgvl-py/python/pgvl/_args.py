"""Argument checks shared by the package's entry points.

Every check names the argument: a value of the wrong type raises `TypeError`, a value of the
right type that is out of range, non-finite or of the wrong shape raises `ValueError`.
"""

from __future__ import annotations

import numbers
import os
from typing import Any

import numpy as np

#: The largest seed the worlds and planners take (an unsigned 64-bit integer).
MAX_SEED = 2**64 - 1

_F32_MAX = float(np.finfo(np.float32).max)


def _type(value: Any) -> str:
    return type(value).__name__


def path(value: Any, name: str) -> str:
    """`value` as a non-empty path string, or an error naming `name`."""
    try:
        p = os.fspath(value)
    except TypeError:
        raise TypeError(f"{name}: expected a path (str or os.PathLike), got {_type(value)}") from None
    if isinstance(p, bytes):
        p = os.fsdecode(p)
    if not p:
        raise ValueError(f"{name}: expected a non-empty path")
    if "\0" in p:
        raise ValueError(f"{name} {p!r}: a path cannot hold a NUL character")
    return p


def string(value: Any, name: str) -> str:
    """`value` as a non-empty string, or an error naming `name`."""
    if not isinstance(value, str):
        raise TypeError(f"{name}: expected a string, got {_type(value)}")
    if not value:
        raise ValueError(f"{name}: expected a non-empty string")
    return value


def integer(value: Any, name: str, lo: int | None = None, hi: int | None = None) -> int:
    """`value` as an int within `[lo, hi]` (a bool is not an integer here)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} = {value!r}: expected an integer, got {_type(value)}")
    v = int(value)
    if lo is not None and v < lo:
        raise ValueError(f"{name} = {v}: expected at least {lo}")
    if hi is not None and v > hi:
        raise ValueError(f"{name} = {v}: expected at most {hi}")
    return v


def seed(value: Any, name: str = "seed") -> int:
    """A seed: an integer from 0 to 2**64 - 1."""
    return integer(value, name, 0, MAX_SEED)


def boolean(value: Any, name: str) -> bool:
    """`value` as a bool (Python's or numpy's), or a `TypeError` naming `name`."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} = {value!r}: expected True or False, got {_type(value)}")
    return bool(value)


def real(value: Any, name: str) -> float:
    """`value` as a finite float, or an error naming `name`."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} = {value!r}: expected a number, got {_type(value)}")
    v = float(value)
    if not np.isfinite(v):
        raise ValueError(f"{name} = {v}: expected a finite number")
    return v


def at(a: np.ndarray, flat: int) -> str:
    """`" at index i"` (or `(i, j)`) of the `flat`-th value of `a`; empty for a scalar."""
    if a.ndim == 0:
        return ""
    idx = np.unravel_index(flat, a.shape)
    return f" at index {int(idx[0]) if len(idx) == 1 else tuple(int(i) for i in idx)}"


def _is_real(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def numbers_of(value: Any, name: str) -> np.ndarray:
    """`value` as a float64 array of real numbers (any shape), or an error naming `name`: a
    `TypeError` for what is not numbers (strings, None, objects, complex, bools), a `ValueError`
    for a ragged nesting of lists."""
    try:
        a = np.asarray(value)
    except ValueError as e:
        raise ValueError(f"{name}: not an array of one shape ({e})") from None
    if a.dtype.kind in "iuf":
        return a.astype(np.float64, copy=False)
    if a.dtype.kind == "O" and all(_is_real(v) for v in a.flat):
        # Python ints beyond int64, or a mix of numbers numpy keeps as objects.
        try:
            return a.astype(np.float64)
        except OverflowError:
            raise ValueError(f"{name}: a value beyond float64's range") from None
    raise TypeError(f"{name}: expected real numbers, got an array of {a.dtype} ({_type(value)})")


def finite(value: Any, name: str, want: tuple[int, ...] | None = None) -> np.ndarray:
    """`value` as a float32 array of finite values (of shape `want`, where given), or an error
    naming `name` and the index of the first value that is not finite (or not as a float32)."""
    a = numbers_of(value, name)
    if want is not None:
        shape(a, want, name)
    with np.errstate(over="ignore", invalid="ignore"):
        f = a.astype(np.float32)
    bad = ~np.isfinite(f)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        v = a.flat[i]
        why = "expected finite values" if not np.isfinite(v) else "beyond float32's range"
        raise ValueError(f"{name}: {v}{at(a, i)}, {why}")
    return f


def actions(value: Any, name: str, want: tuple[int, ...]) -> np.ndarray:
    """Continuous actions of shape `want` as float32: a non-finite value raises `ValueError`
    naming `name` and its index; finite values beyond float32's range are kept at its largest
    value (the world clips every action to the action space in any case)."""
    a = shape(numbers_of(value, name), want, name)
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name}: {a.flat[i]}{at(a, i)}, expected finite values")
    return np.clip(a, -_F32_MAX, _F32_MAX).astype(np.float32)


def move_indices(value: Any, name: str, want: tuple[int, ...], n: int) -> np.ndarray:
    """Move indices of a `Discrete(n)` space, of shape `want`: a `TypeError` naming `name` for
    what is not a number (a string, None, a bool), a `ValueError` for a value outside `0..n-1`
    (a fraction, NaN, a negative or too large index) or the wrong shape."""
    if isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} = {value!r}: expected an integer move index 0-{n - 1}, got bool")
    try:
        a = np.asarray(value)
    except ValueError as e:
        raise ValueError(f"{name}: not an array of one shape ({e})") from None
    kind = a.dtype.kind
    if kind == "O" and all(isinstance(v, numbers.Integral) and not isinstance(v, bool) for v in a.flat):
        # Python ints beyond int64: out of the space.
        raise ValueError(f"{name} = {value!r}: outside the move indices 0-{n - 1}")
    if kind not in "iuf":
        raise TypeError(f"{name} = {value!r}: expected an integer move index 0-{n - 1}, got {a.dtype} ({_type(value)})")
    shape(a, want, name)
    if kind == "f":
        bad = ~(np.isfinite(a) & (a == np.round(a)))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{name}: {a.flat[i]}{at(a, i)} is not a whole move index 0-{n - 1}")
    out = ((a < 0) | (a > n - 1)).reshape(-1)
    if out.any():
        i = int(np.flatnonzero(out)[0])
        raise ValueError(f"{name}: {a.flat[i]}{at(a, i)} is outside the move indices 0-{n - 1}")
    return a.astype(np.int64)


def shape(a: np.ndarray, want: tuple[int, ...], name: str) -> np.ndarray:
    """`a` if it has shape `want`, else a `ValueError` naming `name`."""
    if a.shape != want:
        raise ValueError(f"{name}: shape {a.shape}, expected {want}")
    return a
