"""The render worker: one thread, one GL context, a bounded queue of jobs.

Requests submit a job (a function of the :class:`Renderer`) and await its
future. A full queue refuses at once (:class:`QueueFull`) instead of piling
up; a request that must first read and decode its upload reserves its place
before it does (:meth:`RenderWorker.reserve`), so that the uploads being read
count against the queue too and a burst is refused before it is in memory.
A job no one waits for any more (timeout, client gone: :meth:`RenderWorker.abandon`)
is skipped if it is still queued, and gives its place back at once, or stops at
its next stage or pass if it is running; a job that raises hands the exception to its
caller and the worker goes on.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from renderer.errors import GPUError, RenderInterrupted
from renderer.pipeline import Renderer

Job = Callable[[Renderer], Any]


class QueueFull(Exception):
    """The render queue holds ``queue_size`` jobs already."""


class Reservation:
    """A place in the queue held for a job not yet submitted (see RenderWorker.reserve):
    taken by :meth:`RenderWorker.submit`, or given back by :meth:`release`."""

    def __init__(self, worker: RenderWorker) -> None:
        self._worker: RenderWorker | None = worker

    def take(self) -> bool:
        """Whether the place was still held (and is now the job's)."""
        worker, self._worker = self._worker, None
        return worker is not None

    def release(self) -> None:
        """Give the place back unless a job took it. Safe to call twice."""
        worker, self._worker = self._worker, None
        if worker is not None:
            worker._give_back()


class RenderWorker:
    def __init__(
        self, queue_size: int, device: int | None = None, require_gpu: bool | None = None
    ) -> None:
        # The queue holds futures; their jobs (and the frames those hold) are in
        # ``_waiting`` until they run. A job cancelled while queued is dropped from it at
        # once: its place is free for a new request and its frame's memory let go,
        # while its future waits in the queue, a few bytes, for the worker to pass over.
        self._jobs: queue.Queue[Future[Any] | None] = queue.Queue()
        self._queue_size = queue_size
        self._waiting: dict[Future[Any], Job] = {}
        # The job on the GL thread, and the event that interrupts it (abandon, stop).
        self._running: tuple[Future[Any], threading.Event] | None = None
        self._reserved = 0  # places held by requests still reading their uploads
        self.busy = False  # a job is running on the GL thread
        self._device = device
        self._require_gpu = require_gpu  # None: as LENTIMUX_REQUIRE_GPU says
        self._started = threading.Event()
        self._startup_error: BaseException | None = None
        self.gl_renderer = ""
        self.gl_info: dict[str, Any] = {}
        self._thread = threading.Thread(target=self._run, name="lentimux-render", daemon=True)
        self._stopping = False
        # Told each job's outcome on the worker's thread: "done", "failed", "skipped"
        # (cancelled before it ran) or "interrupted" (abandoned while it ran). The app
        # counts them for /metrics.
        self.on_outcome: Callable[[str], None] = lambda _outcome: None
        # Told the seconds each job that ran took, whatever its end, on the worker's thread.
        self.on_job_seconds: Callable[[float], None] = lambda _seconds: None
        # submit's check and put, against stop's drain, and the waiting jobs; re-entrant,
        # as a job that stop() cancels forgets itself (_forget) under the same lock.
        self._door = threading.RLock()

    def start(self) -> None:
        """Start the thread and wait until its GL context exists (or failed); once started,
        another call only reports how that went."""
        if not self._started.is_set() and not self._thread.is_alive():
            self._thread.start()
        self._started.wait()
        if self._startup_error is not None:
            raise self._startup_error

    def _run(self) -> None:
        try:
            renderer = Renderer(self._device, self._require_gpu)
        except BaseException as exc:  # reported to start(), which re-raises it
            self._startup_error = exc
            self._started.set()
            return
        self.gl_renderer = renderer.gl_renderer
        self.gl_info = dict(renderer.info)
        self._started.set()
        try:
            while (future := self._jobs.get()) is not None:
                try:
                    self._run_job(renderer, future)
                finally:
                    with self._door:
                        self._running = None
        finally:
            renderer.close()

    def _run_job(self, renderer: Renderer, future: Future[Any]) -> None:
        stop = threading.Event()
        with self._door:
            job = self._forget(future)
            if self._stopping and job is not None:  # taken off the queue as stop() drained it
                future.cancel()
                job = None
            # Running from here for abandon: it interrupts, as cancel() no longer can.
            self._running = (future, stop)
        if job is None or not future.set_running_or_notify_cancel():
            self.on_outcome("skipped")  # abandoned while waiting
            return
        began = time.perf_counter()
        self.busy = True
        try:
            with renderer.interruptible(stop):
                result = job(renderer)
        except BaseException as exc:  # the caller maps it; the worker goes on
            self.busy = False
            self.on_job_seconds(time.perf_counter() - began)
            self.on_outcome("interrupted" if isinstance(exc, RenderInterrupted) else "failed")
            future.set_exception(exc)
        else:
            self.busy = False
            self.on_job_seconds(time.perf_counter() - began)
            self.on_outcome("done")
            future.set_result(result)

    def abandon(self, future: Future[Any]) -> None:
        """Let go of a job no one waits for any more: dropped if it is still queued (its
        place free at once), stopped at its next stage or pass if it is running."""
        with self._door:  # against the worker taking the job: one or the other
            if self._running is not None and self._running[0] is future:
                self._running[1].set()
            else:
                future.cancel()

    def reserve(self) -> Reservation:
        """Hold a place in the queue for a job to be submitted once its input is read;
        QueueFull where none is free (the queued jobs and the places held fill it)."""
        with self._door:
            if self._stopping or not self.alive:
                raise GPUError("the render worker is not running")
            if self.saturated:
                raise QueueFull("the render queue is full; retry shortly")
            self._reserved += 1
            return Reservation(self)

    def _give_back(self) -> None:
        with self._door:
            self._reserved -= 1

    def submit(self, job: Job, reservation: Reservation | None = None) -> Future[Any]:
        """Queue ``job`` in the place ``reservation`` holds, or in a free one."""
        future: Future[Any] = Future()
        with self._door:
            if self._stopping or not self.alive:
                if reservation is not None:
                    reservation.release()
                raise GPUError("the render worker is not running")
            held = reservation is not None and reservation.take()
            if held:
                self._reserved -= 1
            elif self.saturated:
                raise QueueFull("the render queue is full; retry shortly")
            self._waiting[future] = job
            self._jobs.put_nowait(future)
        future.add_done_callback(self._forget)  # cancelled while queued: let go at once
        return future

    def _forget(self, future: Future[Any]) -> Job | None:
        """Take ``future``'s job out of the waiting ones: the job, or None if it was
        let go already (cancelled)."""
        with self._door:
            return self._waiting.pop(future, None)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    @property
    def depth(self) -> int:
        """Jobs queued and still wanted (not yet running, not cancelled)."""
        return len(self._waiting)

    @property
    def saturated(self) -> bool:
        """No place free: the jobs queued and the places held for uploads fill the queue."""
        return len(self._waiting) + self._reserved >= self._queue_size

    def stop(self, running_for: float = 30.0) -> None:
        """Cancel the jobs still queued (their callers are answered as cancelled, and
        none is rendered for a server going away), interrupt the one running at its
        next stage or pass (a server stops once its requests are answered or given up), wait
        up to ``running_for`` seconds for it to end, and close the renderer on its
        thread."""
        with self._door:  # no job comes in after this
            self._stopping = True
            while True:
                try:
                    item = self._jobs.get_nowait()
                except queue.Empty:
                    break
                if item is not None:
                    item.cancel()
            if self._running is not None:
                self._running[1].set()
        if self._thread.is_alive():
            self._jobs.put(None)  # room now
            self._thread.join(timeout=running_for)
