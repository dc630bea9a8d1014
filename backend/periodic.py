"""A daemon thread that calls a function at a fixed interval until stopped.

Used by the reaper (:class:`backend.reaper.ReaperThread`) and the worker heartbeat
(:class:`worker.tasks.Heartbeat`). A failing call is logged and the loop goes on: the
database or the broker may be briefly unavailable.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

log = logging.getLogger("vmast.periodic")

__all__ = ["PeriodicThread"]


class PeriodicThread:
    """Call ``fn()`` every ``interval_s`` seconds in a daemon thread.

    Parameters
    ----------
    fn : callable
        The work of one pass.
    interval_s : float
        Time between passes [s].
    name : str
        Thread name, also used in the warning logged when a pass fails.
    immediately : bool
        Run the first pass at once (default: after the first interval).
    """

    def __init__(self, fn: Callable[[], object], interval_s: float, *, name: str,
                 immediately: bool = False) -> None:
        self.fn = fn
        self.interval_s = interval_s
        self.name = name
        self.immediately = immediately
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _loop(self) -> None:
        if not self.immediately and self._stop.wait(self.interval_s):
            return
        while True:
            try:
                self.fn()
            except Exception as e:
                log.warning("%s: pass failed: %s", self.name, e)
            if self._stop.wait(self.interval_s):
                return

    @property
    def started(self) -> bool:
        """Whether :meth:`start` was called."""
        return self._thread is not None

    def start(self) -> PeriodicThread:
        self._thread = threading.Thread(target=self._loop, name=self.name, daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 10.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=timeout)
