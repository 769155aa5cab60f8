"""Job functions for tests/service/test_workers.py.

They live in their own importable module because spawned workers unpickle
them by module and name.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from typing import Any

init_calls = 0


def record_init(log_path: str) -> None:
    """Initializer: count calls in this process and log our pid to a file."""
    global init_calls
    init_calls += 1
    with open(log_path, "a", encoding="utf-8") as f:
        f.write(f"{os.getpid()}\n")


def record_then_fail(log_path: str) -> None:
    """Idle hook: log our pid to a file, then raise."""
    record_init(log_path)
    raise ValueError("idle hook failed")


def init_info(seconds: float = 0.0) -> tuple[int, int]:
    time.sleep(seconds)
    return os.getpid(), init_calls


def failing_init() -> None:
    raise ValueError("no robot model")


def add(a: int, b: int, *, scale: int = 1) -> int:
    return (a + b) * scale


def echo(value: Any) -> Any:
    return value


def blob(n: int) -> bytes:
    return b"x" * n


def pid_after(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def sleep_then(seconds: float, value: Any) -> Any:
    time.sleep(seconds)
    return value


def burn_cpu(seconds: float) -> tuple[int, float, float]:
    """Busy-loop until this process used `seconds` of CPU: fixed work, not wall time.

    Returns (pid, start, end) on the system-wide monotonic clock.
    """
    start = time.monotonic()
    end_cpu = time.process_time() + seconds
    x = 0
    while time.process_time() < end_cpu:
        for i in range(1000):
            x += i
    return os.getpid(), start, time.monotonic()


def exit_hard(code: int) -> None:
    os._exit(code)


def segfault() -> None:
    os.kill(os.getpid(), signal.SIGSEGV)
    time.sleep(5)  # the signal is delivered before this returns


class JobError(Exception):
    def __init__(self, message: str, code: int, detail: dict[str, Any]) -> None:
        super().__init__(message, code, detail)
        self.code = code
        self.detail = detail


def raise_job_error(code: int) -> None:
    err = JobError("infeasible", code, {"segment": 3})
    err.extra = "set after construction"  # type: ignore[attr-defined]
    raise err


def raise_value_error() -> None:
    raise ValueError("bad waypoint")


class MismatchedInit(Exception):
    """Pickles, but cannot be unpickled: args do not match __init__."""

    def __init__(self, a: int, b: int) -> None:
        super().__init__(f"{a}-{b}")


def raise_unpicklable_args() -> None:
    raise MismatchedInit(1, 2)


class HoldsLock(Exception):
    pass


def raise_unpicklable_attr() -> None:
    err = HoldsLock("with a lock")
    err.lock = threading.Lock()  # type: ignore[attr-defined]
    raise err


def unpicklable_result() -> Any:
    return threading.Lock()
