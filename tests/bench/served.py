"""``topp-service serve`` in a child process for the benches: a free loopback port, its output in a
temporary log file, its tail for error messages, a readiness wait (bench_load, asynchronous, has
its own) and a stop that waits for it (bench_topp, bench_load, random_requests)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = str(Path(__file__).resolve().parents[2])
HOST = "127.0.0.1"  # loopback only, by construction


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


class ServedProcess:
    """The server on ``workers`` worker processes; ``env`` adds to the environment (TOPP_* settings),
    ``args`` to the command line."""

    def __init__(self, workers: int, prefix: str, env: dict[str, str] | None = None, args: tuple[str, ...] = ()):
        self.port = free_port()
        self.url = f"http://{HOST}:{self.port}"
        self.log = tempfile.NamedTemporaryFile("w+", prefix=prefix, suffix=".log", delete=False)
        environment = dict(os.environ, PYTHONPATH=REPO + os.pathsep + os.environ.get("PYTHONPATH", ""), **(env or {}))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "service.cli", "serve", "--host", HOST, "--port", str(self.port),
             "--workers", str(workers), *args],
            cwd=REPO, env=environment, stdout=self.log, stderr=subprocess.STDOUT,
        )

    def tail(self, lines: int = 30) -> str:
        self.log.flush()
        return "".join(Path(self.log.name).read_text().splitlines(keepends=True)[-lines:])

    def wait_ready(self, client, timeout: float = 180.0) -> float:
        """Seconds until GET /readyz answers 200 (``client``: an httpx.Client); RuntimeError, with
        the log's tail, if the server exits or is not ready within ``timeout`` s."""
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < timeout:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}:\n{self.tail()}")
            try:
                if client.get(self.url + "/readyz", timeout=2.0).status_code == 200:
                    return time.perf_counter() - t0
            except Exception:  # noqa: BLE001 - not listening yet
                pass
            time.sleep(0.1)
        raise RuntimeError(f"server not ready after {timeout:.0f} s:\n{self.tail()}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        os.unlink(self.log.name)
