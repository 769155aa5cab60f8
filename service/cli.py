"""Command line of topp-service.

  topp-service serve [--host H] [--port P] [--workers N]   the HTTP service
  topp-service solve REQUEST.json [-o RESPONSE.json]        one request, no server
  topp-service plot RESPONSE.json -o PLOT.png               an answer's panels (.png, .svg, .pdf)
  topp-service kubernetes --image IMAGE [--replicas N] [--workers W]   manifests of a fleet (YAML)

solve answers as POST /v1/trajectories, /v1/profiles or /v1/trajectories/batch would (chosen by the
request's shape), under the same caps and time budget (TOPP_* settings); '-' reads stdin, and without
-o the answer goes to stdout. Exit status: 0 answered; 1 a problem (its problem+json on stderr, nothing written); 2 a
usage error.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path

import uvicorn

EXIT_OK, EXIT_PROBLEM, EXIT_USAGE = 0, 1, 2
logger = logging.getLogger(__name__)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="topp-service", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    serve = sub.add_parser("serve", help="start the HTTP service")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--workers", type=int, default=None, help="solver worker processes (default: CPU count)")
    serve.add_argument("--log-level", default=os.environ.get("TOPP_LOG_LEVEL", "info"))
    solve = sub.add_parser("solve", help="answer one request file as the service would, without a server")
    solve.add_argument("request", help="request JSON file ('-': stdin)")
    solve.add_argument("-o", "--output", help="answer file (default: stdout); not written for a problem")
    plot = sub.add_parser("plot", help="draw an answer's panels (q, qd, qdd, jerk, torque, phase plane)")
    plot.add_argument("response", help="answer JSON file of POST /v1/trajectories or /v1/profiles ('-': stdin)")
    plot.add_argument("-o", "--output", required=True, help="image file; the format by its extension: .png, .svg, .pdf")
    add_kubernetes_command(sub)
    args = parser.parse_args(argv)
    if args.command == "kubernetes":
        return kubernetes(args)
    if args.command == "serve":
        return _serve(args)
    if args.command == "solve":
        return _solve(args)
    return _plot(args)


def _usage(message: str) -> int:
    print(f"topp-service: error: {message}", file=sys.stderr)
    return EXIT_USAGE


def _read(name: str) -> bytes:
    return sys.stdin.buffer.read() if name == "-" else Path(name).read_bytes()


def _serve(args) -> int:
    from . import observe
    from .app import create_app
    from .limits_middleware import protocol_class
    from .settings import Settings

    observe.configure(args.log_level)  # JSON lines; one per request from service.access
    overrides = {"workers": args.workers} if args.workers else {}
    settings = Settings(**overrides)
    app = create_app(settings)
    config = uvicorn.Config(
        app, host=args.host, port=args.port, log_level=args.log_level.lower(), log_config=None, access_log=False,
        http=protocol_class(settings.header_timeout_s, settings.max_connections),
    )
    DrainingServer(config, app, settings.shutdown_drain_s).run()
    return EXIT_OK


def _solve(args) -> int:
    try:
        raw = _read(args.request)
    except OSError as exc:
        return _usage(f"cannot read the request {args.request}: {exc.strerror or exc}")
    from . import offline

    try:
        answer = offline.solve(raw)
    except offline.UsageError as exc:
        return _usage(str(exc))
    if not answer.ok:
        sys.stderr.buffer.write(answer.content + b"\n")
        return EXIT_PROBLEM
    if args.output is None:
        sys.stdout.buffer.write(answer.content + b"\n")
        sys.stdout.flush()
        return EXIT_OK
    try:
        Path(args.output).write_bytes(answer.content)
    except OSError as exc:
        return _usage(f"cannot write {args.output}: {exc.strerror or exc}")
    return EXIT_OK


def _plot(args) -> int:
    from . import plot

    output = Path(args.output)
    if output.suffix.lower().lstrip(".") not in plot.FORMATS:
        return _usage(f"unknown image format '{output.suffix}' of {output}: use .png, .svg or .pdf")
    try:
        answer = json.loads(_read(args.response))
    except OSError as exc:
        return _usage(f"cannot read the answer {args.response}: {exc.strerror or exc}")
    except ValueError as exc:
        return _usage(f"{args.response} is not JSON: {exc}")
    if not isinstance(answer, dict):
        return _usage(f"{args.response} is not an answer of the service (a JSON object)")
    try:
        figure = plot.draw(answer, output)
    except plot.NotAnAnswer as exc:
        return _usage(f"{args.response}: {exc}")
    except (KeyError, TypeError, IndexError, ValueError) as exc:
        return _usage(f"{args.response} is not an answer of the service: {type(exc).__name__} {exc}")
    except OSError as exc:
        return _usage(f"cannot write {output}: {exc.strerror or exc}")
    for note in figure.notes:
        print(f"topp-service plot: left out: {note}", file=sys.stderr)
    return EXIT_OK


def _count(low: int, high: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{value} is outside [{low}, {high}]")
        return value

    return parse


def _image(text: str) -> str:
    if not text or any(c.isspace() for c in text):
        raise argparse.ArgumentTypeError(f"not a container image reference: {text!r}")
    return text


def add_kubernetes_command(sub) -> None:
    k8s = sub.add_parser(
        "kubernetes", help="print Kubernetes manifests of a fleet (YAML on stdout)",
        description="Deployment (probes, resources per worker, non-root, read-only root filesystem, graceful "
        "shutdown), Service, HorizontalPodAutoscaler (CPU 70%%, N to 4N replicas) and PodDisruptionBudget.",
    )
    k8s.add_argument("--image", required=True, type=_image,
                     help="the service's image, e.g. registry.example.com/topp-service:0.1.0")
    k8s.add_argument("--replicas", type=_count(1, 1000), default=2, metavar="N",
                     help="replicas, the autoscaler's minimum; its maximum is 4N (default 2)")
    k8s.add_argument("--workers", type=_count(1, 64), default=2, metavar="W",
                     help="solver workers per replica, and its CPU request in cores (default 2)")


def kubernetes(args: argparse.Namespace) -> int:
    from . import kubernetes as k8s

    comment = (f"topp-service kubernetes --image {args.image} --replicas {args.replicas} --workers {args.workers}\n"
               f"apply with: kubectl apply -f FILE")
    print(k8s.to_yaml(k8s.manifests(args.image, args.replicas, args.workers), comment), end="")
    return EXIT_OK


class DrainingServer(uvicorn.Server):
    """uvicorn's server, telling the app when shutdown begins (/readyz then answers 503) and, with a
    drain period, serving on for that long first, so that a load balancer polling readiness stops
    sending before the listener closes. A second signal stops at once (gracefully, as uvicorn does)."""

    def __init__(self, config: uvicorn.Config, app, drain_s: float) -> None:
        super().__init__(config)
        self.app, self.drain_s = app, drain_s
        self.drain_until: float | None = None
        self.drain_logged = False

    def handle_exit(self, sig, frame) -> None:
        # A signal handler: no logging here (its lock may be held by the interrupted code).
        self.app.state.shutting_down = True
        if self.drain_s > 0 and self.drain_until is None:
            self.drain_until = time.monotonic() + self.drain_s
            return
        super().handle_exit(sig, frame)

    async def on_tick(self, counter: int) -> bool:
        if self.drain_until is not None:
            if not self.drain_logged:
                self.drain_logged = True
                logger.info("shutting down: /readyz answers 503, serving on for %g s", self.drain_s)
            if time.monotonic() >= self.drain_until:
                self.should_exit = True
        return await super().on_tick(counter)


if __name__ == "__main__":
    sys.exit(main())
