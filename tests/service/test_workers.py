"""Tests for service.workers.WorkerPool (real spawned processes, no mocks)."""

from __future__ import annotations

import asyncio
import functools
import os
import pickle
import signal
import sys
import time
from collections.abc import Awaitable, Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import pytest

# Job functions must be importable by name in spawned workers; spawn passes
# our sys.path on, so this works whatever pytest's import mode is.
_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

import _worker_jobs as jobs  # noqa: E402

from service.workers import (  # noqa: E402
    PoolError,
    PoolSaturated,
    SolveTimeout,
    WorkerCrashed,
    WorkerPool,
)

T = TypeVar("T")


# -- helpers and fixtures -------------------------------------------------


async def until(predicate: Callable[[], bool], timeout: float = 15.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not reached in time")
        await asyncio.sleep(0.01)


async def wait_full_strength(pool: WorkerPool) -> None:
    await until(lambda: pool.ready and pool.busy == 0 and pool.waiting == 0)


async def worker_pids(pool: WorkerPool) -> set[int]:
    """Pids of all workers: overlapping jobs force one job onto each worker."""
    pids = await asyncio.gather(
        *(pool.run(jobs.pid_after, 0.2, timeout=10) for _ in range(pool.size))
    )
    assert len(set(pids)) == pool.size
    return set(pids)


def pid_exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.fixture(scope="module")
def runner() -> Iterator[asyncio.Runner]:
    # One loop for the module so the shared pool (bound to its loop) survives
    # across tests.
    with asyncio.Runner() as r:
        yield r


@pytest.fixture(scope="module")
def init_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("workers") / "init-pids.txt"


@pytest.fixture(scope="module")
def shared_pool(runner: asyncio.Runner, init_log: Path) -> Iterator[WorkerPool]:
    pool = WorkerPool(
        size=2,
        max_queue=8,
        initializer=functools.partial(jobs.record_init, str(init_log)),
    )
    runner.run(pool.start())
    yield pool
    runner.run(pool.close())


@pytest.fixture
def pool(shared_pool: WorkerPool, runner: asyncio.Runner) -> WorkerPool:
    """The shared pool, back at full strength after whatever the last test did."""
    runner.run(wait_full_strength(shared_pool))
    return shared_pool


@pytest.fixture
def run(runner: asyncio.Runner) -> Callable[[Awaitable[T]], T]:
    def _run(aw: Awaitable[T]) -> T:
        return runner.run(aw)  # type: ignore[arg-type]

    return _run


# -- initializer ----------------------------------------------------------


def test_initializer_runs_once_per_worker(
    pool: WorkerPool, run: Callable[[Awaitable[Any]], Any], init_log: Path
) -> None:
    async def scenario() -> None:
        for _ in range(3):
            infos = await asyncio.gather(
                *(pool.run(jobs.init_info, 0.2, timeout=10) for _ in range(pool.size))
            )
            pids = {pid for pid, _ in infos}
            assert len(pids) == pool.size
            assert all(calls == 1 for _, calls in infos)
        logged = init_log.read_text().split()
        for pid in pids:
            assert logged.count(str(pid)) == 1
        # Ran in the workers, never in the server process.
        assert jobs.init_calls == 0

    run(scenario())


def test_initializer_failure_fails_start(run: Callable[[Awaitable[Any]], Any]) -> None:
    async def scenario() -> None:
        pool = WorkerPool(size=1, max_queue=0, initializer=jobs.failing_init)
        with pytest.raises(PoolError) as info:
            await pool.start()
        assert isinstance(info.value.__cause__, ValueError)
        assert "no robot model" in str(info.value.__cause__)
        assert not pool.ready
        await pool.close()

    run(scenario())


def test_run_before_start_raises(run: Callable[[Awaitable[Any]], Any]) -> None:
    with pytest.raises(PoolError):
        run(WorkerPool(size=1, max_queue=0).run(jobs.add, 1, 2, timeout=1))


# -- results and errors ---------------------------------------------------


def test_result_round_trip(pool: WorkerPool, run: Callable[[Awaitable[Any]], Any]) -> None:
    async def scenario() -> None:
        assert await pool.run(jobs.add, 2, 3, scale=10, timeout=5) == 50
        value = {"q": [0.0, 1.5, -2.25], "limits": (1, 2), "name": "ur5", "none": None}
        assert await pool.run(jobs.echo, value, timeout=5) == value
        # Several MB: exercises a reply far larger than the pipe buffer.
        data = await pool.run(jobs.blob, 5_000_000, timeout=5)
        assert data == b"x" * 5_000_000
        assert pool.busy == 0 and pool.waiting == 0

    run(scenario())


def test_exception_type_and_attributes_preserved(
    pool: WorkerPool, run: Callable[[Awaitable[Any]], Any]
) -> None:
    async def scenario() -> None:
        restarts = pool.restarts
        with pytest.raises(jobs.JobError) as info:
            await pool.run(jobs.raise_job_error, 42, timeout=5)
        err = info.value
        assert type(err) is jobs.JobError
        assert err.args == ("infeasible", 42, {"segment": 3})
        assert err.code == 42
        assert err.detail == {"segment": 3}
        assert err.extra == "set after construction"  # type: ignore[attr-defined]
        assert any("raise_job_error" in note for note in err.__notes__)

        with pytest.raises(ValueError, match="bad waypoint"):
            await pool.run(jobs.raise_value_error, timeout=5)
        # Ordinary job errors do not cost a worker.
        assert pool.restarts == restarts
        assert await pool.run(jobs.add, 1, 1, timeout=5) == 2

    run(scenario())


@pytest.mark.parametrize(
    ("job", "fragment"),
    [
        (jobs.raise_unpicklable_args, "MismatchedInit"),
        (jobs.raise_unpicklable_attr, "HoldsLock"),
        (jobs.unpicklable_result, "could not be pickled"),
    ],
)
def test_unpicklable_reply_becomes_runtime_error(
    pool: WorkerPool, run: Callable[[Awaitable[Any]], Any], job: Callable[[], Any], fragment: str
) -> None:
    async def scenario() -> None:
        restarts = pool.restarts
        with pytest.raises(RuntimeError, match=fragment) as info:
            await pool.run(job, timeout=5)
        assert type(info.value) is RuntimeError
        assert pool.restarts == restarts
        assert await pool.run(jobs.add, 2, 2, timeout=5) == 4

    run(scenario())


def test_unpicklable_job_is_rejected_without_losing_the_worker(
    pool: WorkerPool, run: Callable[[Awaitable[Any]], Any]
) -> None:
    async def scenario() -> None:
        restarts = pool.restarts
        with pytest.raises((pickle.PicklingError, AttributeError, TypeError)):
            await pool.run(lambda: 1, timeout=5)
        assert pool.restarts == restarts
        assert pool.busy == 0
        assert await pool.run(jobs.add, 3, 4, timeout=5) == 7

    run(scenario())


# -- timeouts, crashes, cancellation --------------------------------------


def test_timeout_kills_and_replaces_worker(
    pool: WorkerPool, run: Callable[[Awaitable[Any]], Any]
) -> None:
    async def scenario() -> None:
        before = await worker_pids(pool)
        restarts = pool.restarts
        start = time.monotonic()
        with pytest.raises(SolveTimeout) as info:
            await pool.run(jobs.sleep_then, 30, "late", timeout=0.5)
        elapsed = time.monotonic() - start
        assert 0.5 <= elapsed < 2.0
        assert info.value.timeout == 0.5
        assert isinstance(info.value, PoolError)
        assert pool.restarts == restarts + 1
        assert await pool.run(jobs.add, 20, 22, timeout=5) == 42

        await wait_full_strength(pool)
        after = await worker_pids(pool)
        assert len(before & after) == 1  # exactly the timed-out worker was replaced
        (killed,) = before - after
        assert not pid_exists(killed)

    run(scenario())


@pytest.mark.parametrize(
    ("job", "args", "exitcode"),
    [
        (jobs.exit_hard, (3,), 3),
        (jobs.segfault, (), -signal.SIGSEGV),
    ],
    ids=["os._exit", "SIGSEGV"],
)
def test_crash_raises_and_pool_recovers(
    pool: WorkerPool,
    run: Callable[[Awaitable[Any]], Any],
    job: Callable[..., Any],
    args: tuple[Any, ...],
    exitcode: int,
) -> None:
    async def scenario() -> None:
        restarts = pool.restarts
        start = time.monotonic()
        with pytest.raises(WorkerCrashed) as info:
            await pool.run(job, *args, timeout=10)
        assert time.monotonic() - start < 3.0
        assert info.value.exitcode == exitcode
        assert pool.restarts == restarts + 1
        assert await pool.run(jobs.add, 5, 5, timeout=5) == 10

        await wait_full_strength(pool)
        assert pool.size == 2
        assert len(await worker_pids(pool)) == 2

    run(scenario())


def test_dead_idle_worker_is_never_handed_out(
    pool: WorkerPool, run: Callable[[Awaitable[Any]], Any]
) -> None:
    async def scenario() -> None:
        victim, *_ = await worker_pids(pool)
        restarts = pool.restarts
        os.kill(victim, signal.SIGKILL)
        await asyncio.sleep(0.2)
        results = await asyncio.gather(
            *(pool.run(jobs.pid_after, 0.05, timeout=10) for _ in range(4))
        )
        assert victim not in results
        assert pool.restarts == restarts + 1
        await wait_full_strength(pool)

    run(scenario())


def test_cancelled_job_never_leaks_its_reply(
    pool: WorkerPool, run: Callable[[Awaitable[Any]], Any]
) -> None:
    async def scenario() -> None:
        restarts = pool.restarts
        task = asyncio.create_task(pool.run(jobs.sleep_then, 0.5, "stale", timeout=10))
        await until(lambda: pool.busy == 1)
        await asyncio.sleep(0.1)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        assert pool.busy == 0
        assert pool.restarts == restarts + 1  # cancellation retires the worker
        # Outlive the stale job; every reply must still match its own job.
        results = await asyncio.gather(
            *(pool.run(jobs.sleep_then, 0.15, f"fresh-{i}", timeout=10) for i in range(6))
        )
        assert results == [f"fresh-{i}" for i in range(6)]

    run(scenario())


def test_cancelled_waiter_leaves_the_queue(
    pool: WorkerPool, run: Callable[[Awaitable[Any]], Any]
) -> None:
    async def scenario() -> None:
        restarts = pool.restarts
        running = [
            asyncio.create_task(pool.run(jobs.sleep_then, 0.4, i, timeout=10)) for i in range(2)
        ]
        await until(lambda: pool.busy == 2)
        queued = asyncio.create_task(pool.run(jobs.add, 1, 1, timeout=10))
        await until(lambda: pool.waiting == 1)
        queued.cancel()
        with pytest.raises(asyncio.CancelledError):
            await queued
        assert pool.waiting == 0
        assert await asyncio.gather(*running) == [0, 1]
        assert pool.restarts == restarts  # no worker was involved
        assert await pool.run(jobs.add, 1, 1, timeout=5) == 2

    run(scenario())


# -- idle hook ------------------------------------------------------------


def test_idle_hook_runs_once_per_idle_wait(tmp_path: Path) -> None:
    log = tmp_path / "idle-pids.txt"

    def calls() -> list[str]:
        return log.read_text().split() if log.exists() else []

    async def scenario() -> None:
        hook = functools.partial(jobs.record_init, str(log))
        async with WorkerPool(size=1, max_queue=0, on_idle=hook, idle_after_s=0.2) as pool:
            await until(lambda: len(calls()) == 1)  # the wait since its start
            await asyncio.sleep(1.0)  # five idle periods' length: still that one wait
            (pid,) = calls()
            assert await pool.run(jobs.pid_after, 0.0, timeout=5) == int(pid)  # in the worker
            await until(lambda: len(calls()) == 2)
            await asyncio.sleep(1.0)
            assert calls() == [pid, pid]

    asyncio.run(scenario())


def test_failing_idle_hook_keeps_the_worker(tmp_path: Path) -> None:
    log = tmp_path / "idle-pids.txt"

    async def scenario() -> None:
        hook = functools.partial(jobs.record_then_fail, str(log))
        async with WorkerPool(size=1, max_queue=0, on_idle=hook, idle_after_s=0.01) as pool:
            (pid,) = await worker_pids(pool)
            await asyncio.sleep(0.3)  # 30 idle waits' length: the hooks after the start and that job have run

            def calls() -> int:
                return len(log.read_text().split()) if log.exists() else 0

            for _ in range(3):
                before = calls()
                assert await pool.run(jobs.pid_after, 0.0, timeout=5) == pid
                await until(lambda before=before: calls() > before)  # it ran after the job, and raised
            assert await pool.run(jobs.pid_after, 0.0, timeout=5) == pid
            assert pool.restarts == 0

    asyncio.run(scenario())


@pytest.mark.parametrize("idle_after_s", [-1.0, float("nan"), float("inf"), 1e7])
def test_an_idle_wait_poll_cannot_take_is_refused(idle_after_s: float) -> None:
    with pytest.raises(ValueError, match="idle_after_s"):
        WorkerPool(size=1, max_queue=0, idle_after_s=idle_after_s)


# -- capacity -------------------------------------------------------------


def test_saturation_and_close() -> None:
    async def scenario() -> None:
        async with WorkerPool(size=1, max_queue=1) as pool:
            assert pool.ready
            (pid,) = await worker_pids(pool)
            first = asyncio.create_task(pool.run(jobs.sleep_then, 0.6, "first", timeout=5))
            await until(lambda: pool.busy == 1)
            second = asyncio.create_task(pool.run(jobs.sleep_then, 0.0, "second", timeout=5))
            await until(lambda: pool.waiting == 1)

            start = time.monotonic()
            with pytest.raises(PoolSaturated) as info:
                await pool.run(jobs.add, 1, 1, timeout=5)
            assert time.monotonic() - start < 0.1
            assert isinstance(info.value, PoolError)
            assert isinstance(info.value.retry_after, int)
            assert info.value.retry_after >= 1

            assert await first == "first"
            assert await second == "second"
            assert pool.busy == 0 and pool.waiting == 0
        assert not pool.ready
        assert not pid_exists(pid)
        with pytest.raises(PoolError):
            await pool.run(jobs.add, 1, 1, timeout=5)

    asyncio.run(scenario())


def test_jobs_run_in_parallel(pool: WorkerPool, run: Callable[[Awaitable[Any]], Any]) -> None:
    async def measure() -> tuple[float, float, list[tuple[int, float, float]]]:
        start = time.monotonic()
        await pool.run(jobs.burn_cpu, 0.4, timeout=10)
        single = time.monotonic() - start
        start = time.monotonic()
        spans = await asyncio.gather(
            *(pool.run(jobs.burn_cpu, 0.4, timeout=10) for _ in range(2))
        )
        return single, time.monotonic() - start, spans

    # Concurrency, not speed: speed is measured in tests/bench, never asserted in a timed test.
    _single, _pair, spans = run(measure())
    (pid_a, start_a, end_a), (pid_b, start_b, end_b) = spans
    assert pid_a != pid_b
    overlap = min(end_a, end_b) - max(start_a, start_b)
    assert overlap > 0.5 * min(end_a - start_a, end_b - start_b)


def test_event_loop_stays_responsive(
    pool: WorkerPool, run: Callable[[Awaitable[Any]], Any]
) -> None:
    async def scenario() -> None:
        job = asyncio.create_task(pool.run(jobs.burn_cpu, 0.4, timeout=10))
        ticks = 0
        while not job.done():
            await asyncio.sleep(0.01)
            ticks += 1
        await job
        # A blocking recv would freeze the loop for the whole job (~1 tick).
        assert ticks >= 10

    run(scenario())
