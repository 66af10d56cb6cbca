"""Named parameter bundles for the compiled kernels: a numpy structured dtype per bundle,
defined once by its field names, and its numba type for the kernels' signatures.

A bundle is a one-element structured array (``pack``); a kernel reads ``p = bundle[0]`` and
then ``p.name``, never an index into a flat array. Passing it costs about what a plain array
does (a test of the simulator's speed, ``uamkit bench sim``, keeps the loop's overhead).
"""

from __future__ import annotations

import os
from typing import Any

import numba
import numpy as np

from uamkit.errors import UamkitError

DISPATCH = os.environ.get("UAMKIT_KERNEL_DISPATCH", "") not in ("", "0")


def bundle(*fields: str | tuple[str, Any]) -> tuple[np.dtype, Any]:
    """The dtype of a bundle of ``fields`` (names, float64; or (name, dtype)) and the numba
    type of a one-element array of it (``f(..., BUNDLE_T)`` in a kernel's signature)."""
    spec = [(f, np.float64) if isinstance(f, str) else f for f in fields]
    dtype = np.dtype(spec, align=True)
    return dtype, numba.from_dtype(dtype)[::1]


def pack(dtype: np.dtype, **values: Any) -> np.ndarray:
    """A one-element array of bundle ``dtype`` with ``values`` (every field given)."""
    missing = sorted(set(dtype.names or ()) - set(values))
    extra = sorted(set(values) - set(dtype.names or ()))
    if missing or extra:
        raise UamkitError(f"bundle fields missing {missing}, unknown {extra}")
    out = np.zeros(1, dtype=dtype)
    for name, value in values.items():
        out[0][name] = value
    return out


def compiled(kernel: Any, *example: Any) -> Any:
    """The compiled form of ``kernel`` (a numba function with one explicit signature, or for
    the types of the ``example`` arguments), to call without numba's dispatch: the dispatcher
    types every argument on every call, which at the closed loop's rates costs more than the
    kernels themselves (a bundle of arrays, several times more). Its arguments must then be
    of exactly those types; the loop's bundles are made once, of the right ones. With
    ``UAMKIT_KERNEL_DISPATCH=1`` in the environment (read at import) the dispatcher is kept,
    which refuses a wrong type (a test flies the same run both ways)."""
    if DISPATCH:
        return kernel
    if example:
        signature = tuple(numba.typeof(a) for a in example)
        kernel.compile(signature)
        return kernel.overloads[signature].entry_point
    (result,) = kernel.overloads.values()
    return result.entry_point


__all__ = ["bundle", "compiled", "pack"]
