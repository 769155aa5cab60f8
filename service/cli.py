"""Command line: `topp-service serve --host 0.0.0.0 --port 8000 --workers 2`; `topp-service kubernetes
--image IMAGE` prints the manifests of a fleet."""

from __future__ import annotations

import argparse
import logging
import os
import time

import uvicorn

logger = logging.getLogger(__name__)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="topp-service", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    serve = sub.add_parser("serve", help="start the HTTP service")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--workers", type=int, default=None, help="solver worker processes (default: CPU count)")
    serve.add_argument("--log-level", default=os.environ.get("TOPP_LOG_LEVEL", "info"))
    add_kubernetes_command(sub)
    args = parser.parse_args(argv)
    if args.command == "kubernetes":
        return kubernetes(args)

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


def kubernetes(args: argparse.Namespace) -> None:
    from . import kubernetes as k8s

    comment = (f"topp-service kubernetes --image {args.image} --replicas {args.replicas} --workers {args.workers}\n"
               f"apply with: kubectl apply -f FILE")
    print(k8s.to_yaml(k8s.manifests(args.image, args.replicas, args.workers), comment), end="")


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
    main()
