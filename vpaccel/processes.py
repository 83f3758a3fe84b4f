"""Detectors in worker processes: numpy frames in, :class:`~vpaccel.detector.Detection` out.

Threads do not speed up the CPU path much: most of a frame's time is Python and short
numpy calls, which hold the GIL (``docs/readme-threads.md``). Processes have a GIL each, so
``processes`` workers run ``processes`` frames at once on as many cores.

>>> import numpy as np
>>> from vpaccel.processes import DetectorProcesses
>>> with DetectorProcesses(processes=2) as pool:             # doctest: +SKIP
...     results = list(pool.map(frames))                     # in order, two at a time
...     one = pool.detect(np.zeros((324, 576, 3), np.uint8))  # safe from any thread

Each worker is a fresh interpreter (``spawn``: safe whatever threads, Warp or OpenCV the
parent runs) that calls :func:`vpaccel.detect` with the pool's options on one core
(OpenCV and OpenBLAS one thread each, set before the worker imports numpy), so a frame's
answer is the one :func:`vpaccel.detect` gives in this process with those options. As with
any ``spawn`` pool, a script makes it under ``if __name__ == "__main__":`` (the workers
import the script's module). A numpy
frame goes through a shared-memory buffer of its worker (one copy), the answer back pickled
(some 3 kB).
"""

from __future__ import annotations

import os
import queue
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Iterable, Iterator

import numpy as np

from ._checks import check_int

__all__ = ["DetectorProcesses", "WorkerDiedError"]


class WorkerDiedError(RuntimeError):
    """A worker process of :class:`DetectorProcesses` died while it held a frame (the
    frame was not detected; the pool replaced the worker)."""

# one core per worker: the pool provides the parallelism (OpenBLAS reads these at load)
_ONE_THREAD_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
_env_lock = threading.Lock()


def _worker(conn, options: dict) -> None:
    """A worker's loop. Messages: ``("attach", name)`` a new shared frame buffer,
    ``("frame", shape, dtype)`` a frame in it, ``("object", x)`` anything else (checked and
    refused by :func:`vpaccel.detect` as in process), ``None`` the end. Answers:
    ``(True, Detection)`` or ``(False, exception)``."""
    from multiprocessing import shared_memory

    import cv2
    import numpy as np

    import vpaccel

    cv2.setNumThreads(1)
    conn.send((True, "ready"))
    shm = None
    while True:
        msg = conn.recv()
        if msg is None:
            break
        if msg[0] == "attach":
            shm = shared_memory.SharedMemory(name=msg[1])  # the parent's tracker owns it
            continue
        try:
            x = np.ndarray(msg[1], np.dtype(msg[2]), buffer=shm.buf) if msg[0] == "frame" else msg[1]
            conn.send((True, vpaccel.detect(x, **options)))
        except Exception as e:  # handed to the caller, raised there
            conn.send((False, e))
        finally:
            x = None
    conn.close()


class DetectorProcesses:
    """A pool of worker processes, each detecting one frame at a time.

    Parameters
    ----------
    processes : int, optional
        Workers (default: the CPUs, at most 8).
    **options
        Keyword options of :func:`vpaccel.detect` (``preset``, ``camera``,
        ``channel_order``, ``backend``; ``device`` must be the CPU or None), checked here
        as :func:`vpaccel.detect` checks them.

    Raises
    ------
    ValueError, TypeError
        For bad options, when the pool is made.

    Notes
    -----
    :meth:`detect` is safe from any number of threads: a call takes an idle worker (or
    waits for one), so as many threads as workers run frames side by side. Close the pool
    (:meth:`close`, or use it as a context manager) to end the workers.

    A worker that dies (the OOM killer, a signal) is replaced by a fresh one, so that a
    long-running pool (a camera server) keeps its size: found dead when a call takes it,
    it is replaced and the frame goes to the new worker; dead while it held a frame, it
    is replaced and that one call raises :class:`WorkerDiedError` (the frame is not
    detected: call again; it is not retried by itself, since the frame may be what killed
    the worker).
    """

    def __init__(self, *, processes: int | None = None, **options: Any):
        import multiprocessing as mp

        from .detector import check_options

        n = check_int(processes, "processes", lo=1, hi=256) if processes is not None else min(8, os.cpu_count() or 1)
        device = options.get("device")
        if device is not None and str(device).lower() != "cpu":
            raise ValueError(f"`device` must be None or 'cpu' for worker processes; got {device!r}")
        bad = set(options) - {"device", "preset", "camera", "backend", "channel_order"}
        if bad:
            raise TypeError(f"unexpected options for vpaccel.detect: {', '.join(sorted(bad))}")
        checked = dict(zip(("preset", "camera", "backend", "channel_order"), check_options(
            preset=options.get("preset", "default"), camera=options.get("camera"),
            backend=options.get("backend", "auto"), channel_order=options.get("channel_order", "bgr"))))
        self._options = {**options, **checked}
        self._channel_order = checked["channel_order"]
        self._ctx = mp.get_context("spawn")
        self._workers, self._idle = [], queue.Queue()
        self._shm = [None] * n  # each worker's shared frame buffer, made on its first frame
        self._closed = False
        try:
            self._workers = [self._spawn() for _ in range(n)]
            for i, (_, conn) in enumerate(self._workers):
                self._answer(conn)  # ready (or the worker's start-up error)
                self._idle.put(i)
        except BaseException:
            self.close()
            raise

    def _spawn(self) -> tuple:
        """A new worker process and the parent's end of its pipe (not yet ready)."""
        here, there = self._ctx.Pipe()
        p = self._ctx.Process(target=_worker, args=(there, dict(self._options)), daemon=True)
        self._start(p)
        there.close()
        return p, here

    def _replace(self, i: int) -> None:
        """Put a fresh worker in slot ``i`` (its process died); its frame buffer goes too."""
        p, conn = self._workers[i]
        conn.close()
        p.join(timeout=1)
        shm, self._shm[i] = self._shm[i], None
        if shm is not None:
            shm.close()
            shm.unlink()
        self._workers[i] = self._spawn()
        self._answer(self._workers[i][1])

    @staticmethod
    def _start(p) -> None:
        """Start ``p`` with one OpenBLAS / OpenMP thread unless the caller set them."""
        with _env_lock:
            added = [k for k in _ONE_THREAD_ENV if k not in os.environ]
            for k in added:
                os.environ[k] = "1"
            try:
                p.start()
            finally:
                for k in added:
                    os.environ.pop(k, None)

    @staticmethod
    def _answer(conn):
        try:
            ok, value = conn.recv()
        except (EOFError, OSError):
            raise WorkerDiedError("a vpaccel worker process ended unexpectedly") from None
        if not ok:
            raise value
        return value

    @property
    def processes(self) -> int:
        return len(self._workers)

    def detect(self, image: Any):
        """:func:`vpaccel.detect` of one numpy frame in a worker (blocks until done).

        Raises
        ------
        WorkerDiedError
            When the worker died while it held this frame (it is replaced; call again).
        """
        if self._closed:
            raise RuntimeError("the DetectorProcesses pool is closed")
        image = self._host_frame(image)
        i = self._idle.get()
        try:
            if not self._workers[i][0].is_alive():
                self._replace(i)
            try:
                self._workers[i][1].send(self._message(i, image))
            except (BrokenPipeError, ConnectionResetError):  # died before it got the frame
                self._replace(i)
                self._workers[i][1].send(self._message(i, image))
            try:
                return self._answer(self._workers[i][1])
            except WorkerDiedError:
                dead = self._workers[i][0]
                dead.join(timeout=1)
                code = dead.exitcode
                self._replace(i)
                how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit status {code}"
                raise WorkerDiedError(f"the vpaccel worker process died ({how}) while it detected this frame; "
                                      "it was replaced, the frame was not detected (call again)") from None
        finally:
            self._idle.put(i)

    def _host_frame(self, image: Any) -> Any:
        """``image`` as a host array where :func:`vpaccel.devices.as_array` makes one
        (DLPack, PyTorch CPU); anything that is not an array is refused here, by the checks
        of :func:`vpaccel.detect` (a generator or a lambda cannot go to a worker)."""
        from ._checks import prepare_frame
        from .devices import as_array, is_warp_array

        x = as_array(image)
        if isinstance(x, np.ndarray):
            return x
        prepare_frame(x, "image", channel_order=self._channel_order)  # raises for what is not a frame
        return x.numpy() if is_warp_array(x) else x

    def _message(self, i: int, image: Any) -> tuple:
        """The message for worker ``i``: a numpy frame copied into its shared buffer (a new
        one when too small), anything else pickled as it is."""
        if not isinstance(image, np.ndarray) or image.dtype.hasobject or image.nbytes == 0:
            return ("object", image)
        shm = self._shm[i]
        if shm is None or shm.size < image.nbytes:
            from multiprocessing import shared_memory

            new = shared_memory.SharedMemory(create=True, size=image.nbytes)
            self._workers[i][1].send(("attach", new.name))
            self._shm[i] = new
            if shm is not None:
                shm.close()
                shm.unlink()
            shm = new
        np.ndarray(image.shape, image.dtype, buffer=shm.buf)[...] = image
        return ("frame", image.shape, image.dtype.str)

    def map(self, images: Iterable[Any]) -> Iterator:
        """Detections of ``images`` in order, ``processes`` frames at a time."""
        with ThreadPoolExecutor(self.processes) as ex:
            yield from ex.map(self.detect, images)

    def close(self) -> None:
        """End the workers (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for p, conn in self._workers:
            try:
                conn.send(None)
            except (OSError, ValueError):
                pass
        for p, conn in self._workers:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
                p.join()
            conn.close()
        for shm in self._shm:
            if shm is not None:
                shm.close()
                shm.unlink()
        self._shm = [None] * len(self._shm)

    def __enter__(self) -> "DetectorProcesses":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
