"""One BLAS thread for the shaking's time loops (threadpoolctl).

The ETDRK4 pass multiplies the forcing terms of each block of 1024 segments (a
1024 × 37 × 234 product for PF 2.4) between the compiled kernel's chunks, a few
milliseconds apart. With its default threads OpenBLAS wakes a second thread for each
product, which then spins waiting for the next one while the single-threaded kernel runs:
it doubles the shake's CPU time and, on two vCPUs that share a core (or two workers that
each do this), slows the kernel itself. Measured on a 2-vCPU Zen 5 microVM, 200 s event,
four shakes each: PF 2.4 nonlinear 0.45–0.47 s (CPU 0.44–0.47 s) with one thread against
0.47–0.61 s (CPU 0.93–1.15 s) with two; basic 0.18 s against 0.25–0.32 s. One thread also
makes the products' rounding independent of the machine's core count.

The limit is a context: it restores the previous thread counts after the loop, so it does
not change BLAS for the rest of the caller's process.
"""

from __future__ import annotations

import contextlib
import threading

__all__ = ["blas_one_thread"]

_LOCK = threading.Lock()
_CONTROLLER = None


def blas_one_thread():
    """A context manager that limits the process's BLAS libraries to one thread (a no-op
    where threadpoolctl finds none or cannot inspect them)."""
    global _CONTROLLER
    try:
        with _LOCK:
            if _CONTROLLER is None:
                from threadpoolctl import ThreadpoolController

                _CONTROLLER = ThreadpoolController()
        return _CONTROLLER.limit(limits=1, user_api="blas")
    except Exception:   # noqa: BLE001 — an unusual platform: run with the threads it has
        return contextlib.nullcontext()
