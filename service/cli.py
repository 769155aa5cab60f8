"""Command line: `topp-service serve --host 0.0.0.0 --port 8000 --workers 2`."""

from __future__ import annotations

import argparse
import logging
import os


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="topp-service", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    serve = sub.add_parser("serve", help="start the HTTP service")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--workers", type=int, default=None, help="solver worker processes (default: CPU count)")
    serve.add_argument("--log-level", default=os.environ.get("TOPP_LOG_LEVEL", "info"))
    args = parser.parse_args(argv)

    import uvicorn

    from .app import create_app
    from .settings import Settings

    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    logging.getLogger("toppra").setLevel(logging.WARNING)
    overrides = {"workers": args.workers} if args.workers else {}
    app = create_app(Settings(**overrides))
    uvicorn.run(app, host=args.host, port=args.port, log_level=args.log_level.lower(), log_config=None)


if __name__ == "__main__":
    main()
