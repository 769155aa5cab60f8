"""GET /viewer: a page that plots an answer against its limits, and the files it loads.

The page (service/static/viewer.html) sends a request to the solving routes from the browser and
draws the answer with plotly.js. Everything it loads comes from this service, so it works without
internet: the README's example requests (service/static/readme_examples.json, kept equal to the
README by tests/service/test_viewer.py) and plotly.min.js, read from the installed plotly
package, which ships it (package_data/plotly.min.js), rather than from a CDN or a copy of ours.
"""

from __future__ import annotations

import asyncio
import functools
import gzip
import importlib.metadata
import importlib.util
import json
from importlib import resources
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import HTMLResponse, Response

router = APIRouter(tags=["viewer"])

STATIC = resources.files("service") / "static"
# A day: the bundle changes only with the installed plotly, whose version is the ETag.
BUNDLE_MAX_AGE_S = 86_400


@functools.cache
def readme_examples() -> list[dict]:
    """The README's example requests: ``number`` (1-based), ``section``, ``route``, ``body``."""
    return json.loads((STATIC / "readme_examples.json").read_text(encoding="utf-8"))


EXAMPLE_COUNT = len(readme_examples())


def plotly_bundle_path() -> Path | None:
    """plotly.min.js inside the installed plotly package, found without importing plotly."""
    spec = importlib.util.find_spec("plotly")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(next(iter(spec.submodule_search_locations))) / "package_data" / "plotly.min.js"
    return path if path.is_file() else None


@functools.cache
def _bundle() -> tuple[bytes, bytes, str]:
    """(plotly.min.js, its gzip, ETag); read and compressed once per process (~5 MB, ~1.4 MB gzipped)."""
    path = plotly_bundle_path()
    if path is None:
        raise FileNotFoundError("plotly.min.js")
    raw = path.read_bytes()
    return raw, gzip.compress(raw, compresslevel=6, mtime=0), f'"plotly-{importlib.metadata.version("plotly")}"'


@router.get(
    "/viewer",
    response_class=HTMLResponse,
    summary="A page that plots a trajectory against its limits (q, qd, qdd, jerk, torque, the phase plane)",
)
async def viewer(
    example: Annotated[
        int | None,
        Query(ge=1, le=EXAMPLE_COUNT, description=f"count; open with README example N (1 to {EXAMPLE_COUNT}) solved"),
    ] = None,
) -> HTMLResponse:
    # ``example`` is read by the page's script; declared here so that a bad one is a 422 naming it.
    return HTMLResponse((STATIC / "viewer.html").read_text(encoding="utf-8"))


@router.get("/viewer/examples.json", include_in_schema=False)
async def viewer_examples() -> list[dict]:
    return readme_examples()


@router.get("/viewer/plotly.min.js", include_in_schema=False)
async def plotly_js(request: Request) -> Response:
    try:
        raw, zipped, etag = await asyncio.to_thread(_bundle)  # the first call reads and gzips 5 MB
    except FileNotFoundError:
        raise HTTPException(404, "plotly.min.js is not installed: pip install plotly") from None
    headers = {"ETag": etag, "Cache-Control": f"public, max-age={BUNDLE_MAX_AGE_S}", "Vary": "Accept-Encoding"}
    if request.headers.get("if-none-match") == etag:
        return Response(status_code=304, headers=headers)
    if "gzip" in request.headers.get("accept-encoding", "").lower():
        # Already compressed: the GZip middleware passes a response with Content-Encoding through.
        return Response(zipped, media_type="text/javascript", headers={**headers, "Content-Encoding": "gzip"})
    return Response(raw, media_type="text/javascript", headers=headers)
