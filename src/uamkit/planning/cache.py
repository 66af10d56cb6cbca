"""Values the planning layer derives from a chain, made once per chain.

A :class:`~uamkit.vkc.chain.VirtualKinematicChain` is never modified after it is built, so what
the collision model or the verifier derives from it (shapes, pair names, motion bounds) holds
for as long as the chain lives. :class:`PerChain` keeps one such value per chain, and forgets it
when the chain is garbage-collected.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from typing import Generic, TypeVar

from uamkit.vkc.chain import VirtualKinematicChain

T = TypeVar("T")


class PerChain(Generic[T]):
    """``make(vkc)``, computed on the first call for each chain and kept while the chain lives."""

    def __init__(self, make: Callable[[VirtualKinematicChain], T]):
        self._make = make
        self._values: weakref.WeakKeyDictionary[VirtualKinematicChain, T] = (
            weakref.WeakKeyDictionary()
        )

    def __call__(self, vkc: VirtualKinematicChain) -> T:
        value = self._values.get(vkc)
        if value is None:
            value = self._make(vkc)
            self._values[vkc] = value
        return value
