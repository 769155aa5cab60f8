"""Bounded load test of `topp-service serve` on loopback: throughput and latency for 1 and 2 solver
workers, closed-loop at concurrency 1-8, then open-loop Poisson arrivals at 80% of the measured
saturation next to the M/D/c queueing prediction.

    PYTHONPATH=. .venv/bin/python tests/bench/bench_load.py             # ~3 min on 2 cores
    PYTHONPATH=. .venv/bin/python tests/bench/bench_load.py --quick     # ~1 min

Loopback only (a server subprocess on 127.0.0.1, a free port), bounded: a fixed number of requests
per measurement and a wall-clock limit (--max-seconds) past which it stops measuring, reports what
it has and stops the server. No dependency beyond the base install: the client is a minimal
HTTP/1.1 keep-alive client on asyncio streams, so that its own CPU (on the same cores) stays small.

Every request is the README's Panda example (three waypoints, torque limits from the model,
100 ms samples). Latency is measured from the moment a request is due (open loop: its scheduled
arrival, so a late send counts against the server, no coordinated omission) to the last byte of
its answer.

The model: M/D/c, Poisson arrivals at rate lambda, c = workers servers, a deterministic service time
D: the mean time in the worker (Server-Timing ``worker``) of the open-loop requests themselves, so
that it includes what the two workers, the server and this client cost each other on shared cores;
rho = lambda D / c. The time a request spends outside the worker pool (HTTP, validation, encoding,
the transfer) is added as a constant, its median in the same run. The sojourn-time percentiles of
M/D/c come from a simulation (FIFO, 400 000 customers, seeded; exact up to sampling error); its mean
wait is also given by the Cosmetatos approximation (Cosmetatos 1976, "Some approximate equilibrium
results for the multi-server queue (M/G/r)", Operational Research Quarterly 27(3), 615-620):
W_q(M/D/c) ~ 1/2 W_q(M/M/c) [1 + (1 - rho)(c - 1)(sqrt(4 + 5c) - 2) / (16 rho c)].
"""

from __future__ import annotations

import argparse
import asyncio
import datetime
import json
import math
import os
import platform
import random
import sys
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
from tests.bench.served import HOST, ServedProcess  # noqa: E402

BODY = json.dumps({
    "robot": "panda",
    "waypoints": [[0, 0, 0, -1.5, 0, 1.5, 0], [0.5, 0.3, 0, -1.2, 0, 1.6, 0.4], [0.8, 0.1, -0.3, -1.6, 0.2, 1.9, 0.9]],
    "limits": {"acceleration": 5.0, "torque": "model"},
    "sample_period": 0.1,
}).encode()
REQUEST_TIMEOUT_S = 30.0
KEEP_ALIVE_REUSE_S = 3.0  # an idle connection older than this is not reused: the server closes them at 5 s


# --------------------------------------------------------------------------------------------------
# Server and client
# --------------------------------------------------------------------------------------------------


class Server(ServedProcess):
    """`topp-service serve` on a free loopback port, JSON logs to a temporary file."""

    def __init__(self, workers: int) -> None:
        super().__init__(workers, "bench_load_", env={"TOPP_MAX_QUEUE": "512", "TOPP_SOLVE_TIMEOUT_S": "30"})

    async def wait_ready(self, timeout: float = 180.0) -> float:
        started = time.monotonic()
        while time.monotonic() - started < timeout:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}:\n{self.tail()}")
            try:
                conn = await Connection.open(self.port)
                status, _ = await conn.get("/readyz")
                conn.close()
                if status == 200:
                    return time.monotonic() - started
            except OSError:
                pass
            await asyncio.sleep(0.1)
        raise RuntimeError(f"server not ready after {timeout:.0f} s:\n{self.tail()}")

    def memory_mb(self) -> dict[str, list[float]]:
        """Resident (VmRSS) and peak resident (VmHWM) MB of the server process and of each worker."""
        out = {"parent": [], "workers": []}
        for pid in [self.proc.pid, *children(self.proc.pid)]:
            try:
                with open(f"/proc/{pid}/status") as f:
                    fields = dict(line.split(":", 1) for line in f if ":" in line)
                with open(f"/proc/{pid}/cmdline", "rb") as f:
                    cmdline = f.read()
            except OSError:
                continue
            if pid != self.proc.pid and b"spawn_main" not in cmdline:
                continue  # multiprocessing's resource tracker
            rss, hwm = (float(fields[k].split()[0]) / 1024 for k in ("VmRSS", "VmHWM"))
            out["parent" if pid == self.proc.pid else "workers"].append((rss, hwm))
        return out


def children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(entry))
            except OSError:
                continue
    return out


class Connection:
    """One keep-alive HTTP/1.1 connection: a request at a time, the answer read to its last byte."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, port: int) -> None:
        self.reader, self.writer, self.port = reader, writer, port

    @classmethod
    async def open(cls, port: int) -> Connection:
        reader, writer = await asyncio.open_connection(HOST, port)
        return cls(reader, writer, port)

    async def get(self, path: str) -> tuple[int, dict[str, float]]:
        return await self._exchange(f"GET {path} HTTP/1.1\r\nhost: {HOST}\r\n\r\n".encode())

    async def post(self, path: str, body: bytes) -> tuple[int, dict[str, float]]:
        head = (f"POST {path} HTTP/1.1\r\nhost: {HOST}\r\ncontent-type: application/json\r\n"
                f"content-length: {len(body)}\r\n\r\n").encode()
        return await self._exchange(head + body)

    async def _exchange(self, data: bytes) -> tuple[int, dict[str, float]]:
        """The status and the Server-Timing durations (s) of the answer, read to its last byte."""
        self.writer.write(data)
        await self.writer.drain()
        head = await self.reader.readuntil(b"\r\n\r\n")
        lines = head.decode("latin-1").split("\r\n")
        status = int(lines[0].split()[1])
        headers = dict(line.lower().split(": ", 1) for line in lines[1:] if ": " in line)
        await self.reader.readexactly(int(headers.get("content-length", "0")))
        timing = {}
        for part in headers.get("server-timing", "").split(","):
            name, _, dur = part.strip().partition(";dur=")
            if dur:
                timing[name] = float(dur) / 1e3
        return status, timing

    def close(self) -> None:
        self.writer.close()


@dataclass
class Run:
    latencies_s: list[float]
    wall_s: float
    errors: int
    worker_s: list[float]  # each answer's time in its worker (Server-Timing worker): the service time
    outside_s: list[float]  # each answer's latency outside the server's pool call (parse, encode, transfer)

    @property
    def throughput(self) -> float:
        return len(self.latencies_s) / self.wall_s


def percentile(values: list[float], q: float) -> float:
    """The q-quantile (0..1), linear between order statistics."""
    if not values:
        return math.nan
    s = sorted(values)
    k = (len(s) - 1) * q
    lo, hi = math.floor(k), math.ceil(k)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


async def closed_loop(port: int, concurrency: int, requests: int, deadline: float) -> Run:
    """``concurrency`` clients, each sending its next request when its answer arrived."""
    conns = [await Connection.open(port) for _ in range(concurrency)]
    latencies, worker, outside, errors, left = [], [], [], 0, requests

    async def client(index: int) -> None:
        nonlocal errors, left
        while left > 0 and time.monotonic() < deadline:
            left -= 1
            t0 = time.perf_counter()
            try:
                status, timing = await asyncio.wait_for(conns[index].post("/v1/trajectories", BODY),
                                                        REQUEST_TIMEOUT_S)
            except (TimeoutError, OSError, asyncio.IncompleteReadError):
                errors += 1
                conns[index].close()
                conns[index] = await Connection.open(port)
                continue
            if status == 200:
                latencies.append(time.perf_counter() - t0)
                worker.append(timing["worker"])
                outside.append(latencies[-1] - timing["total"])
            else:
                errors += 1

    started = time.perf_counter()
    await asyncio.gather(*(client(i) for i in range(concurrency)))
    wall = time.perf_counter() - started
    for c in conns:
        c.close()
    return Run(latencies, wall, errors, worker, outside)


async def open_loop(port: int, rate: float, requests: int, deadline: float, seed: int) -> Run:
    """Poisson arrivals at ``rate`` per s; each request is sent when due on an idle connection (a new one
    if none is idle), and timed from when it was due."""
    rng = random.Random(seed)
    idle: list[tuple[Connection, float]] = []  # with when each was last used
    latencies, worker, outside, errors = [], [], [], 0

    async def connection() -> Connection:
        while idle:
            conn, used = idle.pop()
            if time.monotonic() - used < KEEP_ALIVE_REUSE_S:
                return conn
            conn.close()  # the server may be closing it (uvicorn's keep-alive timeout, 5 s)
        return await Connection.open(port)

    async def one(due: float) -> None:
        nonlocal errors
        conn = await connection()
        try:
            status, timing = await asyncio.wait_for(conn.post("/v1/trajectories", BODY), REQUEST_TIMEOUT_S)
        except (TimeoutError, OSError, asyncio.IncompleteReadError):
            errors += 1
            conn.close()
            return
        if status == 200:
            latencies.append(time.perf_counter() - due)
            worker.append(timing["worker"])
            outside.append(latencies[-1] - timing["total"])
        else:
            errors += 1
        idle.append((conn, time.monotonic()))

    tasks, started = [], time.perf_counter()
    due = started
    for _ in range(requests):
        due += rng.expovariate(rate)
        delay = due - time.perf_counter()
        if delay > 0:
            await asyncio.sleep(delay)
        if time.monotonic() >= deadline:
            break
        tasks.append(asyncio.create_task(one(due)))
    await asyncio.gather(*tasks)
    wall = time.perf_counter() - started
    for c, _ in idle:
        c.close()
    return Run(latencies, wall, errors, worker, outside)


# --------------------------------------------------------------------------------------------------
# The M/D/c model
# --------------------------------------------------------------------------------------------------


def simulate_mdc(rate: float, service_s: float, servers: int, customers: int = 400_000, seed: int = 1) -> list[float]:
    """Sojourn times (s) of M/D/c FIFO customers, after a warm-up of a tenth of them."""
    rng = random.Random(seed)
    free = [0.0] * servers  # when each server is next free, kept sorted
    t, out = 0.0, []
    for i in range(customers):
        t += rng.expovariate(rate)
        start = max(t, free[0])
        free[0] = start + service_s
        free.sort()
        if i >= customers // 10:
            out.append(start + service_s - t)
    return out


def erlang_c(servers: int, offered: float) -> float:
    """Probability of waiting in M/M/c with offered load a = lambda / mu (Erlang's C formula)."""
    rho = offered / servers
    term, total = 1.0, 1.0
    for k in range(1, servers):
        term *= offered / k
        total += term
    last = term * offered / servers / (1 - rho)
    return last / (total + last)


def cosmetatos_mean_wait(rate: float, service_s: float, servers: int) -> float:
    """Mean wait in queue (s) of M/D/c by the Cosmetatos approximation."""
    offered = rate * service_s
    rho = offered / servers
    wq_mmc = erlang_c(servers, offered) * service_s / (servers * (1 - rho))
    correction = 1 + (1 - rho) * (servers - 1) * (math.sqrt(4 + 5 * servers) - 2) / (16 * rho * servers)
    return 0.5 * wq_mmc * correction


# --------------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------------


class CpuOthers:
    """Cores used by processes other than this one and its descendants (from /proc/stat)."""

    def __init__(self) -> None:
        self.hz = os.sysconf("SC_CLK_TCK")
        self.start = self._snapshot()

    def _snapshot(self) -> tuple[float, float, float]:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
        busy = (v[0] + v[1] + v[2] + v[5] + v[6]) / self.hz
        t = os.times()
        own = t.user + t.system + t.children_user + t.children_system + self._descendants()
        return time.monotonic(), busy, own

    def _descendants(self) -> float:
        total, todo = 0.0, children(os.getpid())
        while todo:
            pid = todo.pop()
            try:
                with open(f"/proc/{pid}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            total += sum(int(x) for x in fields[11:13]) / self.hz
            todo += children(pid)
        return total

    def since_start(self) -> tuple[float, float]:
        (t0, busy0, own0), (t1, busy1, own1) = self.start, self._snapshot()
        return t1 - t0, max(0.0, (busy1 - busy0) - (own1 - own0)) / (t1 - t0)


def wait_idle(limit: float, window: float = 3.0) -> None:
    started = time.monotonic()
    while time.monotonic() - started < limit:
        monitor = CpuOthers()
        time.sleep(window)
        if monitor.since_start()[1] < 0.2:
            return
    if limit > 0:
        print(f"still busy after waiting {limit:.0f} s; measuring anyway", file=sys.stderr)


def mean(values: list[float]) -> float:
    return sum(values) / len(values) if values else math.nan


def ms(seconds: float) -> str:
    return f"{seconds * 1e3:.1f}"


def table(headers: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


async def measure(workers: int, args, deadline: float) -> dict:
    server = Server(workers)
    try:
        ready_s = await server.wait_ready()
        await closed_loop(server.port, workers, args.warmup, deadline)
        closed = {}
        for c in args.concurrency:
            closed[c] = await closed_loop(server.port, c, args.requests, deadline)
            print(f"  {workers} worker(s), concurrency {c}: {closed[c].throughput:.1f} req/s", file=sys.stderr)
        saturation = max(run.throughput for run in closed.values())
        rate = args.load * saturation
        poisson = await open_loop(server.port, rate, args.poisson, deadline, seed=workers)
        print(f"  {workers} worker(s), Poisson at {rate:.1f} req/s: {len(poisson.latencies_s)} answers",
              file=sys.stderr)
        memory = server.memory_mb()
        return {"workers": workers, "ready_s": ready_s, "closed": closed, "saturation": saturation, "rate": rate,
                "poisson": poisson, "memory": memory}
    finally:
        server.stop()


def report(results: list[dict], args, others: tuple[float, float]) -> str:
    out = [f"Measured {datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='minutes')} on "
           f"{os.cpu_count()} cores ({platform.processor() or platform.machine()}), Python "
           f"{platform.python_version()}: `tests/bench/bench_load.py` "
           f"{' '.join(sys.argv[1:]) or '(defaults)'}; request: the README's Panda example (100 ms samples)."]
    rows = []
    for r in results:
        for c, run in r["closed"].items():
            lat = run.latencies_s
            rows.append([r["workers"], c, len(lat), f"{run.throughput:.1f}", ms(percentile(lat, 0.5)),
                         ms(percentile(lat, 0.95)), ms(percentile(lat, 0.99)), ms(mean(run.worker_s)), run.errors])
    out += ["", "Closed loop (each client sends its next request when its answer arrives):", "",
            table(["workers", "concurrency", "requests", "req/s", "p50 ms", "p95 ms", "p99 ms", "worker ms (mean)",
                   "errors"], rows)]
    by_workers = {r["workers"]: r for r in results}
    if 1 in by_workers and 2 in by_workers:
        ratio = by_workers[2]["saturation"] / by_workers[1]["saturation"]
        out += ["", f"Saturation throughput (the highest of the closed-loop rows): {by_workers[1]['saturation']:.1f} "
                f"req/s with 1 worker, {by_workers[2]['saturation']:.1f} with 2: **{ratio:.2f}x** (kept >= 1.7)."]
    rows = []
    for r in results:
        c, run = r["workers"], r["poisson"]
        lat = run.latencies_s
        service, outside = mean(run.worker_s), percentile(run.outside_s, 0.5)
        rho = r["rate"] * service / c
        measured = f"{ms(percentile(lat, 0.5))} / {ms(percentile(lat, 0.95))} / {ms(percentile(lat, 0.99))}"
        if rho >= 1:
            rows.append([c, f"{r['rate']:.1f}", ms(service), f"{rho:.2f}", len(lat), measured, "unstable", "", ""])
            continue
        model = [t + outside for t in simulate_mdc(r["rate"], service, c)]
        p99, p99_model = percentile(lat, 0.99), percentile(model, 0.99)
        rows.append([
            c, f"{r['rate']:.1f}", ms(service), f"{rho:.2f}", f"{len(lat)} ({run.errors} errors)",
            f"{measured} / {ms(mean(lat))}",
            f"{ms(percentile(model, 0.5))} / {ms(percentile(model, 0.95))} / {ms(p99_model)} / {ms(mean(model))}",
            ms(service + cosmetatos_mean_wait(r["rate"], service, c) + outside), f"**{p99 / p99_model:.2f}**",
        ])
    out += ["", f"Open loop, Poisson arrivals at {args.load:.0%} of the saturation throughput, against M/D/c: c = "
            "workers, D = the mean time in the worker of these very requests (Server-Timing), plus the median time "
            "outside the worker pool (HTTP, validation, encoding) as a constant; percentiles simulated, the mean "
            "also by Cosmetatos:", "",
            table(["workers", "lambda req/s", "D ms", "rho", "answers", "measured p50 / p95 / p99 / mean ms",
                   "M/D/c p50 / p95 / p99 / mean ms", "Cosmetatos mean ms", "p99 measured / M/D/c"], rows)]
    wall, foreign = others
    memory = "; ".join(
        f"{r['workers']} worker(s): server " + ", ".join(
            f"{rss:.0f} MB (peak {hwm:.0f})" for rss, hwm in r["memory"]["parent"] + r["memory"]["workers"]
        ).replace(", ", ", workers ", 1)
        for r in results if r["memory"]["parent"]
    )
    out += ["", f"Resident memory after the run: {memory}.",
            f"Other processes used {foreign:.2f} cores of {os.cpu_count()} on average during these {wall:.0f} s."]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--concurrency", type=int, nargs="+", default=[1, 2, 4, 8])
    parser.add_argument("--requests", type=int, default=120, help="requests per closed-loop measurement")
    parser.add_argument("--poisson", type=int, default=800, help="requests of the open-loop measurement")
    parser.add_argument("--load", type=float, default=0.8, help="open-loop rate, a fraction of the saturation")
    parser.add_argument("--warmup", type=int, default=10)
    parser.add_argument("--max-seconds", type=float, default=420.0, help="stop measuring after this long")
    parser.add_argument("--quick", action="store_true", help="40 requests per level, 250 Poisson arrivals")
    parser.add_argument("--wait-idle", type=float, default=0.0, metavar="S",
                        help="first wait up to S s for other processes to use under 0.2 cores (a shared machine)")
    args = parser.parse_args(argv)
    if args.quick:
        args.requests, args.poisson = 40, 250
    if not all(1 <= c <= 64 for c in args.concurrency) or not 0 < args.load < 1:
        parser.error("concurrency in [1, 64], load in (0, 1)")
    wait_idle(args.wait_idle)
    others = CpuOthers()
    deadline = time.monotonic() + args.max_seconds
    results = []
    for workers in args.workers:
        results.append(asyncio.run(measure(workers, args, deadline)))
        if time.monotonic() >= deadline:
            print("stopped at --max-seconds: the tables hold what was measured", file=sys.stderr)
            break
    print(report(results, args, others.since_start()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
