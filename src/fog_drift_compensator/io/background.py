"""Background threads of the replay: a bag writer driven from a thread, and a prefetching
iterator for the reader (both overlap I/O and decoding with computing)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any

__all__ = ['BackgroundWriter', 'prefetch']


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


def prefetch(items: Iterable[Any], depth: int = 2) -> Iterator[Any]:
    """Iterate ``items`` in a background thread, ``depth`` items ahead of the consumer (the
    replay's reader: decoding and stamp re-sorting overlap the compensator, whose compiled
    kernels release the GIL). Items come in order; an exception raised by ``items`` is
    raised here at the item where it occurred; closing this generator early stops the
    thread at its next item."""
    import queue
    import threading

    q: queue.Queue = queue.Queue(maxsize=max(1, int(depth)))
    stop = threading.Event()
    done = object()

    def run() -> None:
        try:
            for item in items:
                while not stop.is_set():
                    try:
                        q.put((True, item), timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put((True, done))
        except BaseException as err:  # noqa: BLE001 - re-raised in the consumer
            q.put((False, err))
        finally:  # a generator stopped early releases what it holds (open files) here
            close = getattr(items, 'close', None)
            if close is not None:
                close()

    thread = threading.Thread(target=run, name='fogdc-prefetch', daemon=True)
    thread.start()
    try:
        while True:
            ok, item = q.get()
            if not ok:
                raise item
            if item is done:
                return
            yield item
    finally:
        stop.set()
        while thread.is_alive():  # unblock a put waiting for room
            try:
                q.get_nowait()
            except queue.Empty:
                thread.join(0.05)
