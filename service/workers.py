"""Asyncio-facing pool of long-lived worker processes for CPU-heavy solves.

This module owns the worker processes: spawning them with the "spawn" start
method (the server has threads, so fork is unsafe), running an optional
initializer once per worker to import heavy libraries and warm caches,
dispatching one job at a time to each worker over a ``multiprocessing.Pipe``,
waiting for replies without blocking the event loop, bounding the wait queue,
and killing and replacing workers that time out, crash, die while idle (noticed
at once through the process sentinel) or are abandoned by a cancelled caller,
so that capacity recovers on its own. Optionally each worker runs under an
address-space limit (RLIMIT_AS), so that a job that exhausts memory fails with
``MemoryLimitExceeded`` instead of drawing the kernel's OOM killer, a job
whose worker died is retried on another worker within what is left of its budget,
and a worker that has waited a while for its next job runs an idle hook (the
server's gives freed memory back to the system).
"""

from __future__ import annotations

import asyncio
import collections
import io
import logging
import math
import multiprocessing
import os
import pickle
import resource
import signal
import threading
import time
import traceback
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from multiprocessing.reduction import ForkingPickler
from types import TracebackType
from typing import Any, TypeVar

__all__ = [
    "MemoryLimitExceeded",
    "PoolError",
    "PoolSaturated",
    "SolveTimeout",
    "WorkerCrashed",
    "WorkerLost",
    "WorkerPool",
]

logger = logging.getLogger(__name__)

T = TypeVar("T")


def _dumps(obj: Any) -> bytes:
    # Not ForkingPickler.dumps: its memoryview over a BytesIO trips
    # BufferError when a traceback cycle keeps it alive.
    buf = io.BytesIO()
    ForkingPickler(buf, pickle.HIGHEST_PROTOCOL).dump(obj)
    return buf.getvalue()


_SHUTDOWN = _dumps(None)
_REPLACE_ATTEMPTS = 5
_MAX_RETRY_AFTER = 60
_MAX_IDLE_S = 1e6  # s; Connection.poll takes at most ~2.1e6 (a C int of ms)


class PoolError(Exception):
    """Base class for errors raised by the worker pool itself."""


class PoolSaturated(PoolError):
    """All workers are busy and the wait queue is full."""

    def __init__(self, retry_after: int) -> None:
        super().__init__(retry_after)
        self.retry_after = retry_after

    def __str__(self) -> str:
        return f"worker pool saturated; retry after {self.retry_after} s"


class SolveTimeout(PoolError):
    """The job ran longer than its timeout; its worker was killed."""

    def __init__(self, timeout: float) -> None:
        super().__init__(timeout)
        self.timeout = timeout

    def __str__(self) -> str:
        return f"job exceeded its {self.timeout:g} s timeout"


class WorkerCrashed(PoolError):
    """The worker process died while running the job."""

    def __init__(self, exitcode: int | None) -> None:
        super().__init__(exitcode)
        self.exitcode = exitcode

    def __str__(self) -> str:
        return f"worker process died during the job (exitcode {self.exitcode})"


class WorkerLost(PoolError):
    """The worker died during the job and no other worker was free within the job's remaining budget."""

    def __init__(self, exitcode: int | None, retry_after: int) -> None:
        super().__init__(exitcode, retry_after)
        self.exitcode = exitcode
        self.retry_after = retry_after

    def __str__(self) -> str:
        return (f"the solver worker died during the job (exitcode {self.exitcode}) and no other worker was free "
                f"within the remaining time budget; retry after {self.retry_after} s")


class MemoryLimitExceeded(PoolError):
    """The job needed more memory than a worker may use (its RLIMIT_AS); the worker was replaced."""

    def __init__(self, limit_mb: int, reason: str) -> None:
        super().__init__(limit_mb, reason)
        self.limit_mb = limit_mb
        self.reason = reason

    def __str__(self) -> str:
        why = f" ({self.reason})" if self.reason else ""
        if not self.limit_mb:  # no limit set: the machine's memory ran out
            return f"the job ran out of memory{why}"
        return f"the job needed more memory than the worker limit of {self.limit_mb} MB{why}"


# --------------------------------------------------------------------------
# Worker side
# --------------------------------------------------------------------------


def _encode(status: str, value: Any) -> bytes:
    """Serialize a reply; any non-"ok" status carries an exception."""
    if status == "ok":
        try:
            return _dumps(("ok", value))
        except MemoryError:
            raise  # reported as such by _worker_main, not as an unpicklable result
        except Exception as exc:
            status = "error"
            value = RuntimeError(f"job result could not be pickled: {exc!r}")
    note = "".join(traceback.format_exception(value))
    try:
        value.add_note(f"Traceback in worker process {os.getpid()}:\n{note}")
    except Exception:
        pass
    try:
        data = _dumps((status, value))
        # Round-trip here: exceptions with custom __init__ often pickle fine
        # but fail to unpickle, which would surface far from the cause.
        pickle.loads(data)
        return data
    except Exception:
        try:
            text = repr(value)
        except Exception:
            text = f"<unrepresentable {type(value).__qualname__}>"
        fallback = RuntimeError(text)
        fallback.add_note(f"Traceback in worker process {os.getpid()}:\n{note}")
        return _dumps((status, fallback))


def _worker_main(
    conn: Connection, initializer: Callable[[], None] | None, memory_limit_mb: int | None = None,
    on_idle: Callable[[], object] | None = None, idle_after_s: float = 0.0,
) -> None:
    """Entry point of a worker process."""
    # Ctrl-C hits the whole process group; let the parent shut us down
    # gracefully instead of dying mid-job.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if memory_limit_mb:
        limit = memory_limit_mb * 2**20
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    try:
        if initializer is not None:
            initializer()
    except BaseException as exc:
        conn.send_bytes(_encode("init_error", exc))
        return
    conn.send(("ready", os.getpid()))
    while True:
        try:
            if on_idle is not None and not conn.poll(idle_after_s):
                try:
                    on_idle()
                except Exception:  # best effort: the worker serves on
                    pass
            data = conn.recv_bytes()
        except (EOFError, OSError):
            return  # parent went away
        try:
            msg = pickle.loads(data)
        except Exception as exc:  # e.g. fn's module not importable here
            conn.send_bytes(_encode("error", exc))
            continue
        if msg is None:
            return
        fn, args, kwargs = msg
        out_of_memory = None
        try:
            reply = _encode("ok", fn(*args, **kwargs))
        except MemoryError as exc:
            out_of_memory = str(exc)  # the reply is built after the except block has freed the job's frames
        except Exception as exc:
            reply = _encode("error", exc)
        del msg, fn, args, kwargs
        if out_of_memory is not None:
            reply = _dumps(("oom", MemoryLimitExceeded(memory_limit_mb or 0, out_of_memory)))
        try:
            conn.send_bytes(reply)
        except OSError:
            return
        del reply


# --------------------------------------------------------------------------
# Parent side
# --------------------------------------------------------------------------


@dataclass(eq=False)
class _Worker:
    process: BaseProcess
    conn: Connection
    pid: int  # cached: BaseProcess.pid raises once the process is closed
    sentinel: int  # readable once the process has exited
    watched: bool = False  # the loop has a reader on the sentinel

    def is_alive(self) -> bool:
        """Polls the child (a waitpid that may reap it) only under its reaper lock; while another
        thread holds that (joining or stopping it), alive until that thread is done."""
        lock = _reaper_lock(self.process)
        if not lock.acquire(blocking=False):
            return True
        try:
            return self.process.is_alive()
        except ValueError:  # process object already closed
            return False
        finally:
            lock.release()

    def close_conn(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass


_reaper_locks: weakref.WeakKeyDictionary[BaseProcess, threading.Lock] = weakref.WeakKeyDictionary()
_reaper_locks_guard = threading.Lock()


def _reaper_lock(process: BaseProcess) -> threading.Lock:
    """The lock every thread holds while it joins, stops or closes ``process``. Two threads reaping one
    child race in waitpid: the loser sees no exit status while the child is gone, takes a dead worker for
    one that survived SIGKILL, and may find the process object closed under it. (The pool's close()
    and a replacement's start-up stop the same fresh worker.) Outside it only multiprocessing's own
    Process.start() polls the other children (its _cleanup), a window of a few bytecodes in which
    a loser usually reads the returncode the winner stored."""
    with _reaper_locks_guard:
        lock = _reaper_locks.get(process)
        if lock is None:
            lock = _reaper_locks[process] = threading.Lock()
        return lock


def _stop_process(process: BaseProcess, grace: float) -> None:
    """Blocking: terminate, then kill if needed, and reap the process."""
    with _reaper_lock(process):
        try:
            pid = process.pid
            if process.exitcode is None:
                process.terminate()
                process.join(grace)
            if process.exitcode is None:
                process.kill()
                process.join(5.0)
            if process.exitcode is None:
                logger.error("worker pid %s did not die after SIGKILL", pid)
                return
            process.close()
        except ValueError:
            return  # already reaped and closed by another owner


def _reap(worker: _Worker, grace: float) -> None:
    _stop_process(worker.process, grace)
    worker.close_conn()


def _join_exitcode(process: BaseProcess, timeout: float) -> int | None:
    with _reaper_lock(process):
        try:
            process.join(timeout)
            return process.exitcode
        except ValueError:  # already reaped and closed by close()
            return None


def _stop_all(processes: list[tuple[BaseProcess, Connection | None]], grace: float) -> None:
    """Blocking: ask every worker to exit, then force the stragglers."""
    for _, conn in processes:
        if conn is None:
            continue
        try:
            conn.send_bytes(_SHUTDOWN)
        except (OSError, ValueError):
            pass
    deadline = time.monotonic() + grace
    for process, _ in processes:
        _join_exitcode(process, max(0.0, deadline - time.monotonic()))
    for process, _ in processes:
        _stop_process(process, 0.5)


def _wake(fut: asyncio.Future[None]) -> None:
    if not fut.done():
        fut.set_result(None)


class WorkerPool:
    """A fixed-size pool of worker processes driven from one event loop."""

    def __init__(
        self,
        size: int,
        max_queue: int,
        initializer: Callable[[], None] | None = None,
        *,
        start_timeout: float = 120.0,
        grace: float = 1.0,
        crash_retries: int = 0,
        memory_limit_mb: int | None = None,
        on_idle: Callable[[], object] | None = None,
        idle_after_s: float = 0.0,
    ) -> None:
        """``crash_retries``: how often a job whose worker died is run again on another worker, within
        its remaining timeout. ``memory_limit_mb``: address-space limit of each worker (None: none).
        ``on_idle``: run in a worker (once) when it has waited ``idle_after_s`` for a job after its
        start or its last job; picklable, its exceptions ignored."""
        if size < 1:
            raise ValueError("size must be >= 1")
        if max_queue < 0:
            raise ValueError("max_queue must be >= 0")
        if not 0.0 <= idle_after_s <= _MAX_IDLE_S:  # (NaN fails too) beyond it Connection.poll overflows
            raise ValueError(f"idle_after_s must be within [0, {_MAX_IDLE_S:g}] s")
        self._size = size
        self._max_queue = max_queue
        self._initializer = initializer
        self._start_timeout = start_timeout
        self._grace = grace
        self._crash_retries = crash_retries
        self._memory_limit_mb = memory_limit_mb
        self._on_idle = on_idle
        self._idle_after_s = idle_after_s
        self._ctx = multiprocessing.get_context("spawn")
        self._loop: asyncio.AbstractEventLoop | None = None
        self._started = False
        self._closed = False
        self._workers: set[_Worker] = set()  # live workers, idle or busy
        self._idle: collections.deque[_Worker] = collections.deque()
        self._waiters: collections.deque[asyncio.Future[_Worker]] = collections.deque()
        self._busy = 0
        self._pending = 0  # replacements in flight
        self._restarts = 0
        self._retries = 0
        self._avg_job = 1.0  # EWMA of job seconds, for retry_after
        self._tasks: set[asyncio.Task[None]] = set()
        self._spawning: set[BaseProcess] = set()  # touched from threads
        self._spawning_lock = threading.Lock()

    # -- stats ------------------------------------------------------------

    @property
    def size(self) -> int:
        return self._size

    @property
    def busy(self) -> int:
        return self._busy

    @property
    def waiting(self) -> int:
        return len(self._waiters)

    @property
    def restarts(self) -> int:
        return self._restarts

    @property
    def retries(self) -> int:
        """Jobs run again after their worker died."""
        return self._retries

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def live(self) -> int:
        """Workers up (idle or busy); 0 before start and after close."""
        if not self._started or self._closed:
            return 0
        return sum(w.is_alive() for w in self._workers)

    @property
    def ready(self) -> bool:
        """At full strength: every worker is up."""
        return self.live == self._size

    # -- lifecycle --------------------------------------------------------

    async def start(self) -> None:
        if self._started or self._closed:
            raise PoolError("pool already started or closed")
        self._loop = asyncio.get_running_loop()
        workers = await asyncio.to_thread(self._spawn_many, self._size)
        if self._closed:  # closed while starting
            await asyncio.to_thread(_stop_all, [(w.process, w.conn) for w in workers], 0.0)
            for w in workers:
                w.close_conn()
            return
        self._workers.update(workers)
        self._idle.extend(workers)
        for w in workers:
            self._watch(w)
        self._started = True
        logger.info("worker pool started with %d workers", self._size)

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._fail_waiters(PoolError("worker pool is closed"))
        idle = list(self._idle)
        everyone = list(self._workers)
        for w in everyone:
            self._unwatch(w)
        self._idle.clear()
        self._workers.clear()
        with self._spawning_lock:
            spawning = list(self._spawning)
        targets = [(w.process, w.conn) for w in everyone]
        targets += [(p, None) for p in spawning]
        await asyncio.to_thread(_stop_all, targets, self._grace)
        # Busy workers' connections are closed by their run() call, which
        # still owns them.
        for w in idle:
            w.close_conn()
        if self._tasks:
            await asyncio.gather(*self._tasks, return_exceptions=True)
        logger.info("worker pool closed")

    async def __aenter__(self) -> WorkerPool:
        await self.start()
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.close()

    # -- running jobs -----------------------------------------------------

    async def run(self, fn: Callable[..., T], *args: Any, timeout: float, **kwargs: Any) -> T:
        """Run ``fn(*args, **kwargs)`` in a worker; ``timeout`` bounds the computation.

        The budget starts when a worker takes the job. If that worker dies during the job (killed
        from outside, a native crash), the job runs again on another worker, up to ``crash_retries``
        times, within what is left of the budget: ``WorkerLost`` when none is free in time,
        ``WorkerCrashed`` when the last attempt crashed too.
        """
        if timeout <= 0:
            raise ValueError("timeout must be > 0")
        loop = self._check_loop()
        worker = await self._acquire()
        deadline = loop.time() + timeout
        retries_left = self._crash_retries
        while True:
            self._busy += 1
            try:
                return await self._execute(loop, worker, fn, args, kwargs, deadline - loop.time(), timeout)
            except WorkerCrashed as crash:
                if retries_left <= 0:
                    raise
                retries_left -= 1
                exitcode = crash.exitcode
            finally:
                self._busy -= 1
            self._retries += 1
            logger.warning("retrying job %s on another worker", getattr(fn, "__qualname__", fn))
            worker = await self._acquire_within(deadline, exitcode)

    async def _acquire_within(self, deadline: float, exitcode: int | None) -> _Worker:
        """A worker for a job's retry, ahead of the queue, before ``deadline`` (loop time)."""
        assert self._loop is not None
        remaining = deadline - self._loop.time()
        try:
            if remaining <= 0:
                raise TimeoutError
            async with asyncio.timeout(remaining):
                worker = await self._acquire(retry=True)
        except TimeoutError:
            raise WorkerLost(exitcode, self._retry_after()) from None
        if deadline - self._loop.time() <= 0:
            self._release(worker)
            raise WorkerLost(exitcode, self._retry_after())
        return worker

    def _check_loop(self) -> asyncio.AbstractEventLoop:
        if not self._started or self._closed:
            raise PoolError("worker pool is not running")
        loop = asyncio.get_running_loop()
        if loop is not self._loop:
            raise RuntimeError("WorkerPool used from a different event loop than start()")
        return loop

    async def _execute(
        self,
        loop: asyncio.AbstractEventLoop,
        worker: _Worker,
        fn: Callable[..., T],
        args: tuple[Any, ...],
        kwargs: dict[str, Any],
        timeout: float,
        budget: float,
    ) -> T:
        """One attempt: ``timeout`` is what is left of the job's ``budget`` (both s)."""
        keep = False  # whether the worker is known clean and can be reused
        try:
            try:
                payload = _dumps((fn, args, kwargs))
            except Exception:
                keep = True  # nothing was sent
                raise
            try:
                # Blocks only while the idle worker drains a payload larger
                # than the pipe buffer, i.e. at memory speed.
                worker.conn.send_bytes(payload)
            except OSError:
                raise WorkerCrashed(await self._exitcode(worker)) from None

            started = time.monotonic()
            fut: asyncio.Future[None] = loop.create_future()
            fd = worker.conn.fileno()
            loop.add_reader(fd, _wake, fut)
            try:
                async with asyncio.timeout(timeout):
                    await fut
            except TimeoutError:
                self._record(timeout)
                logger.warning("job %s timed out after %g s; killing worker pid %s",
                               getattr(fn, "__qualname__", fn), budget, worker.pid)
                raise SolveTimeout(budget) from None
            except asyncio.CancelledError:
                # Kill and replace (keep=False) so the stale reply can never reach another job.
                logger.info("job %s cancelled; replacing worker pid %s",
                            getattr(fn, "__qualname__", fn), worker.pid)
                raise
            finally:
                loop.remove_reader(fd)

            # Readable means the worker has serialized its whole reply and is
            # writing it, so this recv finishes at memory speed.
            try:
                data = worker.conn.recv_bytes()
            except (EOFError, OSError):
                if self._closed:
                    raise PoolError("worker pool closed while the job was running") from None
                exitcode = await self._exitcode(worker)
                logger.warning("worker pid %s died during job %s (exitcode %s)",
                               worker.pid, getattr(fn, "__qualname__", fn), exitcode)
                raise WorkerCrashed(exitcode) from None
            keep = True
            self._record(time.monotonic() - started)
            try:
                status, value = pickle.loads(data)
            except Exception as exc:
                raise RuntimeError(f"could not unpickle worker reply: {exc!r}") from exc
            if status == "ok":
                return value  # type: ignore[no-any-return]
            if status == "oom":
                # A failed allocation may leave native state half-built: replace the worker.
                keep = False
                logger.warning("job %s ran out of memory in worker pid %s (limit %s MB); replacing it",
                               getattr(fn, "__qualname__", fn), worker.pid, self._memory_limit_mb)
            raise value
        finally:
            if keep:
                self._release(worker)
            else:
                self._retire(worker)

    async def _exitcode(self, worker: _Worker) -> int | None:
        # EOF can precede the kernel marking the process exited.
        return await asyncio.to_thread(_join_exitcode, worker.process, 1.0)

    def _record(self, seconds: float) -> None:
        self._avg_job = 0.8 * self._avg_job + 0.2 * seconds

    def _retry_after(self) -> int:
        estimate = self._avg_job * (len(self._waiters) + 1) / self._size
        return max(1, min(_MAX_RETRY_AFTER, math.ceil(estimate)))

    # -- worker bookkeeping (event loop thread only) ----------------------

    async def _acquire(self, retry: bool = False) -> _Worker:
        """An idle worker, else a place in the queue; a retry waits ahead of the queue and beyond its cap
        (its request was admitted already)."""
        while True:
            while self._idle:
                worker = self._idle.popleft()
                if worker.is_alive():
                    return worker
                self._retire_dead(worker)
            if not self._workers and self._pending == 0:
                raise PoolError("worker pool has no live workers")
            if not retry and len(self._waiters) >= self._max_queue:
                raise PoolSaturated(self._retry_after())
            assert self._loop is not None
            fut: asyncio.Future[_Worker] = self._loop.create_future()
            if retry:
                self._waiters.appendleft(fut)
            else:
                self._waiters.append(fut)
            try:
                worker = await fut
            except asyncio.CancelledError:
                if fut.done() and not fut.cancelled() and fut.exception() is None:
                    self._release(fut.result())  # handed over just as we were cancelled
                else:
                    try:
                        self._waiters.remove(fut)
                    except ValueError:
                        pass
                raise
            if worker.is_alive():
                return worker
            self._retire_dead(worker)

    def _release(self, worker: _Worker) -> None:
        if self._closed:
            worker.close_conn()
            return
        while self._waiters:
            fut = self._waiters.popleft()
            if not fut.done():
                fut.set_result(worker)
                return
        self._idle.append(worker)

    def _watch(self, worker: _Worker) -> None:
        assert self._loop is not None
        self._loop.add_reader(worker.sentinel, self._on_exit, worker)
        worker.watched = True

    def _unwatch(self, worker: _Worker) -> None:
        # once only: after close() has closed the sentinel its fd number may be another file's reader
        if self._loop is not None and worker.watched:
            self._loop.remove_reader(worker.sentinel)
            worker.watched = False

    def _on_exit(self, worker: _Worker) -> None:
        """The worker's process ended. Idle: replace it now, so capacity and /readyz recover without
        waiting for a job to find it. Busy: its job sees EOF on the pipe and retires it."""
        self._unwatch(worker)
        if worker in self._idle:
            self._idle.remove(worker)
            self._retire_dead(worker)

    def _retire_dead(self, worker: _Worker) -> None:
        logger.warning("worker pid %s found dead while idle", worker.pid)
        self._retire(worker)

    def _retire(self, worker: _Worker) -> None:
        """Drop a worker that may be mid-job; reap and replace it in the background."""
        self._unwatch(worker)  # before _reap closes the sentinel
        self._workers.discard(worker)
        if self._closed:
            worker.close_conn()  # close() already stops every process it knew about
            return
        assert self._loop is not None
        self._restarts += 1
        self._pending += 1
        task = self._loop.create_task(self._replace(worker))
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _replace(self, old: _Worker) -> None:
        try:
            await asyncio.to_thread(_reap, old, 0.5)
            delay = 0.5
            for attempt in range(1, _REPLACE_ATTEMPTS + 1):
                if self._closed:
                    return
                try:
                    [new] = await asyncio.to_thread(self._spawn_many, 1)
                except Exception:
                    if self._closed:
                        return
                    logger.exception("starting replacement worker failed (attempt %d/%d)",
                                     attempt, _REPLACE_ATTEMPTS)
                    await asyncio.sleep(delay)
                    delay *= 2
                    continue
                if self._closed:
                    await asyncio.to_thread(_reap, new, 0.5)
                    return
                self._workers.add(new)
                self._watch(new)
                self._release(new)
                logger.info("replacement worker pid %s ready", new.pid)
                return
            logger.error("giving up on replacing a worker; pool capacity is reduced")
        finally:
            self._pending -= 1
            if not self._workers and self._pending == 0 and not self._closed:
                self._fail_waiters(PoolError("worker pool has no live workers"))

    def _fail_waiters(self, exc: PoolError) -> None:
        while self._waiters:
            fut = self._waiters.popleft()
            if not fut.done():
                fut.set_exception(exc)

    # -- spawning (runs in a thread) --------------------------------------

    def _spawn_many(self, count: int) -> list[_Worker]:
        """Blocking: start ``count`` workers and wait until each finished its initializer."""
        launched: list[_Worker] = []
        try:
            for _ in range(count):
                launched.append(self._launch())
            deadline = time.monotonic() + self._start_timeout
            for worker in launched:
                self._handshake(worker, deadline)
        except BaseException:
            for worker in launched:
                _reap(worker, 0.0)
            raise
        finally:
            with self._spawning_lock:
                for worker in launched:
                    self._spawning.discard(worker.process)
        return launched

    def _launch(self) -> _Worker:
        parent_conn, child_conn = self._ctx.Pipe(duplex=True)
        process = self._ctx.Process(
            target=_worker_main,
            args=(child_conn, self._initializer, self._memory_limit_mb, self._on_idle, self._idle_after_s),
            name="topp-worker",
            daemon=True,  # multiprocessing kills daemonic children at interpreter exit
        )
        try:
            process.start()
        except BaseException:
            parent_conn.close()
            raise
        finally:
            # Only the child may hold its end, or we would never see EOF on a crash.
            child_conn.close()
        # Registered so close() can kill workers stuck in their initializer.
        with self._spawning_lock:
            self._spawning.add(process)
        assert process.pid is not None
        return _Worker(process, parent_conn, process.pid, process.sentinel)

    def _handshake(self, worker: _Worker, deadline: float) -> None:
        conn = worker.conn
        if not conn.poll(max(0.0, deadline - time.monotonic())):
            raise PoolError(
                f"worker did not finish its initializer within {self._start_timeout:g} s"
            )
        try:
            status, value = conn.recv()
        except (EOFError, OSError):
            raise PoolError(
                f"worker exited during startup (exitcode {_join_exitcode(worker.process, 1.0)})"
            ) from None
        if status == "init_error":
            raise PoolError(f"worker initializer failed: {value!r}") from value
        logger.debug("worker pid %s ready", value)
