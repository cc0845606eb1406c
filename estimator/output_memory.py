"""Memory for the replay's output arrays, kept for the next replay once the arrays are gone.

A replay writes about 160 bytes per IMU sample (232 with GPS or barometer aiding) into the
arrays it returns. Memory new to the process costs the kernel a fault and a zeroed page per
4 KiB before the first write: on a 2-core virtual machine zeroing alone was a quarter of a
2-million-sample aided replay (``clear_page_erms`` in ``perf``). So outputs of 4 MiB and more
come from mappings kept here. An array's owner, as numpy sees it, is a lease on one mapping;
every view of the array keeps the lease, so the mapping comes back only when the last of them
is freed. It then waits in a free list, resident, for the next replay to write into without
faulting. At most ``MAX_FREE_BYTES`` wait; beyond that the longest unused are unmapped.

Waiting pages are not marked ``MADV_FREE``: the kernel then cleans their page-table entries,
and the next replay's first write to each page costs more than the replay's own work on it
(``benchmarks/estimator_vs_vqf.py``'s 2-million-sample replays on a 2-core virtual machine:
GPS-aided 4.87 M samples/s with the marking, 5.33 without; 6-axis 9.2 and 10.2).
"""

from __future__ import annotations

import mmap
import os
import threading
import weakref

import numpy as np

# numpy asks the kernel for transparent huge pages from this size on (its allocator's rule);
# these mappings use plain pages: the first touch of huge pages new to the process can be
# slow (on a 2-core virtual machine, ``benchmarks/estimator_vs_vqf.py``: a process's first
# replay of 2 million samples took 1.5 s on them and 0.5 s on plain pages).
MIN_BYTES = 1 << 22


def _max_free_bytes() -> int:
    """A sixteenth of the physical memory, at most 1 GiB (1 GiB where it is not known): room
    for a 2-million-sample aided replay's outputs (460 MB) on a machine of 8 GB."""
    try:
        physical = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return 1 << 30
    return min(1 << 30, physical // 16)


MAX_FREE_BYTES = _max_free_bytes()

_FLOAT64 = np.dtype(np.float64).str


class _Mapping:
    """One private anonymous mapping, faulted in whole by the call that makes it where Linux
    offers that (``MAP_POPULATE``: cheaper than a fault per page as the replay first writes it)."""

    __slots__ = ("memory", "bytes", "address", "_bytes_view")

    def __init__(self, nbytes: int) -> None:
        flags = mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | getattr(mmap, "MAP_POPULATE", 0)
        self.memory = mmap.mmap(-1, nbytes, flags=flags)
        self.bytes = nbytes
        self._bytes_view = np.frombuffer(self.memory, dtype=np.uint8)  # keeps the address valid
        self.address = self._bytes_view.ctypes.data


class _Lease:
    """The owner numpy records for an array on a mapping (its ``__array_interface__``)."""

    __slots__ = ("__array_interface__", "mapping", "__weakref__")


_free: list[_Mapping] = []
# Re-entrant: a lease can be freed, and its mapping given back, by a garbage collection that
# runs while this thread is taking one.
_lock = threading.RLock()


def _give_back(mapping: _Mapping) -> None:
    with _lock:
        _free.append(mapping)
        total = sum(m.bytes for m in _free)
        while total > MAX_FREE_BYTES:
            total -= _free.pop(0).bytes  # the longest unused; unmapped once unreferenced


def _take(nbytes: int) -> _Mapping:
    """A free mapping of at least nbytes and at most twice that (the smallest such), or a new one."""
    with _lock:
        fits = [i for i, m in enumerate(_free) if nbytes <= m.bytes <= 2 * nbytes]
        if fits:
            return _free.pop(min(fits, key=lambda i: _free[i].bytes))
    return _Mapping(nbytes)


def float64_array(shape: tuple[int, ...]) -> np.ndarray:
    """An uninitialised C-contiguous float64 array: as numpy gives it below ``MIN_BYTES`` or
    where the system has no anonymous mappings, from a kept mapping from there on."""
    count = int(np.prod(shape))
    if 8 * count < MIN_BYTES or not hasattr(mmap, "MAP_PRIVATE"):
        return np.empty(shape)
    mapping = _take(8 * count)
    lease = _Lease()
    lease.mapping = mapping
    lease.__array_interface__ = {"shape": tuple(shape), "typestr": _FLOAT64, "data": (mapping.address, False), "version": 3}
    weakref.finalize(lease, _give_back, mapping).atexit = False  # at exit the memory goes anyway
    return np.asarray(lease)
