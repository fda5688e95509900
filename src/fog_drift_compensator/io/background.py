"""A bag writer driven from a background thread (overlaps writing with computing)."""

from __future__ import annotations

from typing import Any

__all__ = ['BackgroundWriter']


class BackgroundWriter:
    """Run the output writer's calls in one background thread, overlapping them with the
    compensator (the writer packs records with numpy and compresses in its own pool, both
    mostly outside the GIL). At most ``depth`` batches wait; the first error is re-raised
    in the caller at the next submit or at close."""

    def __init__(self, writer: Any, depth: int = 2) -> None:
        import queue
        import threading

        self.writer = writer
        self._q: queue.Queue = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name='fogdc-replay-writer',
                                        daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            job = self._q.get()
            if job is None:
                return
            if self._error is None:
                try:
                    for fn, args in job:
                        fn(*args)
                except BaseException as err:  # noqa: BLE001 - re-raised in the caller
                    self._error = err

    def _check(self) -> None:
        if self._error is not None:
            raise self._error

    def submit(self, job: list) -> None:
        self._check()
        self._q.put(job)

    def close(self) -> None:
        self._q.put(None)
        self._thread.join()
        self._check()
        self.writer.close()

    def abort(self) -> None:
        self._q.put(None)
        self._thread.join()
        self.writer.abort()
