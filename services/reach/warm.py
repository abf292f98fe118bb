"""Compile and cache the reach gate's kernels: ``python -m services.reach.warm``.

The gate's compiled kernels (shared/reach/_kernels.py) take about 10 s to compile; numba
caches the machine code on disk (``NUMBA_CACHE_DIR`` or next to the module). The server
image runs this at build (deploy/Dockerfile), so a gate starts with a warm cache instead
of holding every robot for the first 10 s. It runs the service's own cycle on the
benchmark's scenes (static, and with a person: the stepwise obstacle bands), so every
kernel is compiled for exactly the argument types the service passes.
"""

from __future__ import annotations

import time

from services.reach.bench import service_bench


def main() -> None:
    t = time.perf_counter()
    for dynamic in (False, True):
        service_bench(2, repeats=1, warmup=0, dynamic=dynamic)
    print(f"reach kernels compiled and cached in {time.perf_counter() - t:.1f} s")


if __name__ == "__main__":
    main()
