"""Scratch memory kept from one evaluation to the next.

A linear-model point evaluates eight trees and marches their pathways: each pass needs
buffers of a few megabytes that it does not return. Allocated afresh each time, such
buffers are often handed back to the system when freed and fault in again at the next
allocation, page by page, and start cold in the cache; that costs as much as the
evaluation itself. A :class:`Workspace` keeps them: each named buffer grows to the largest
size asked of it and is reused. Not thread-safe: one per thread.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import DTypeLike


class Workspace:
    """Named scratch arrays, reused from one call to the next (one workspace per thread).

    Examples
    --------
    >>> work = Workspace()
    >>> a = work.array("spectra", (2, 3), complex)
    >>> b = work.array("spectra", (4,), complex)  # the same memory, another shape
    >>> a.shape, b.shape, work.nbytes
    ((2, 3), (4,), 96)
    """

    __slots__ = ("_buffers",)

    def __init__(self) -> None:
        self._buffers: dict[str, np.ndarray] = {}

    def array(self, name: str, shape: tuple[int, ...], dtype: DTypeLike = np.float64
              ) -> np.ndarray:
        """A C-contiguous array of ``shape`` in the buffer ``name`` (contents undefined; an
        earlier array from the same buffer is overwritten by writes to this one)."""
        dtype = np.dtype(dtype)
        size = math.prod(int(n) for n in shape)
        buf = self._buffers.get(name)
        if buf is None or buf.dtype != dtype or buf.size < size:
            buf = self._buffers[name] = np.empty(size, dtype=dtype)
        return buf[:size].reshape(shape)

    @property
    def nbytes(self) -> int:
        """Bytes held, all buffers together."""
        return sum(int(b.nbytes) for b in self._buffers.values())
