"""Memory freed while a command reads logs goes back to the system, so its peak is its data's."""

from __future__ import annotations

import ctypes
import os
import sys

#: glibc's `mallopt` parameter of the size from which a block is its own mapping.
_M_MMAP_THRESHOLD = -3
#: glibc's initial threshold (128 KiB), kept: glibc raises it after every large free.
_MMAP_THRESHOLD_BYTES = 128 << 10


def return_freed_memory() -> None:
    """Make the allocators of this process give freed memory back at once (a variable the user set wins).

    Called first thing by the commands that read logs, before the data libraries are imported.

    Two allocators keep it for reuse. glibc raises its mmap threshold each time a large block is
    freed (up to 32 MB), after which arrays of that size come from a heap that seldom shrinks; a
    fixed threshold (`mallopt`, as the `MALLOC_MMAP_THRESHOLD_` variable sets it) keeps them mapped
    apart and unmapped when freed. Arrow's mimalloc pool, which holds pandas' strings, keeps freed
    pages; its system pool is malloc. Ingesting the 10-hour benchmark tlog (130 MB) so peaks at
    259 MB instead of 335 MB (`python -m benchmarks ingest_memory`), for about 10 % more time.
    """
    if "MALLOC_MMAP_THRESHOLD_" not in os.environ:
        mallopt = getattr(ctypes.CDLL(None), "mallopt", None)  # glibc and musl; not macOS
        if mallopt is not None:
            mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_BYTES)
    if "ARROW_DEFAULT_MEMORY_POOL" not in os.environ:
        os.environ["ARROW_DEFAULT_MEMORY_POOL"] = "system"  # read as Arrow makes its pool; and by workers
        if (pyarrow := sys.modules.get("pyarrow")) is not None:  # already made
            pyarrow.set_memory_pool(pyarrow.system_memory_pool())
