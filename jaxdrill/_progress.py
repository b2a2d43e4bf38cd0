"""Progress display of long commands: a "compiling…" spinner, then a bar (tqdm, to stderr).

The bar is drawn from Python between pieces of work (segments of a solve, chunks of a sweep),
never from a host callback inside a compiled program: such programs are not written to JAX's
persistent compilation cache (:mod:`jaxdrill.cache`).
"""

from __future__ import annotations

import threading

__all__ = ["Spinner", "Bar"]


class Spinner:
    """An indeterminate bar with the elapsed time, refreshed by a thread while the main thread
    traces and compiles; ``close()`` ends it."""

    def __init__(self, desc: str = "compiling…", interval: float = 0.25):
        from tqdm.auto import tqdm

        self._bar = tqdm(total=None, desc=desc, bar_format="{desc} {elapsed}", leave=False)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(interval,), daemon=True)
        self._thread.start()

    def _run(self, interval):
        while not self._stop.wait(interval):
            self._bar.refresh()

    def close(self):
        self._stop.set()
        self._thread.join()
        self._bar.close()


class Bar:
    """A bar over ``total`` units, moved to absolute positions."""

    def __init__(self, total: float, desc: str = "", unit: str = "it"):
        from tqdm.auto import tqdm

        self._bar = tqdm(total=total, desc=desc, unit=unit,
                         bar_format="{desc} {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} "
                         "{unit} [{elapsed}<{remaining}]")

    def to(self, position: float):
        self._bar.update(position - self._bar.n)

    def close(self):
        self._bar.close()
