"""GET /viewer and the files it loads, through the shared app; the page in a browser is
tests/service/test_viewer_browser.py.

The README's example requests are package data of the viewer (service/static/readme_examples.json)
and must stay equal to the README's, parsed as tests/service/test_readme_examples.py parses them:
after changing an example, rewrite the file with ``python -m tests.service.test_viewer``.
"""

from __future__ import annotations

import json
import re
from fnmatch import fnmatch
from pathlib import Path

from service.routes import viewer
from tests.service.test_readme_examples import EXAMPLES, README

ROOT = Path(__file__).resolve().parents[2]
STATIC = ROOT / "service" / "static"
EXAMPLES_FILE = STATIC / "readme_examples.json"


def readme_examples() -> list[dict]:
    return [{"number": k + 1, "section": e.section, "route": e.route, "body": e.body} for k, e in enumerate(EXAMPLES)]


def test_the_viewer_examples_are_the_readme_examples():
    assert json.loads(EXAMPLES_FILE.read_text()) == readme_examples(), (
        "service/static/readme_examples.json differs from the README: python -m tests.service.test_viewer"
    )
    assert viewer.readme_examples() == readme_examples()  # what the service reads is that file


def test_the_static_files_are_package_data():
    # A non-editable install ships only what package-data names (checked against a wheel build).
    table = (ROOT / "pyproject.toml").read_text().split("[tool.setuptools.package-data]", 1)[1].split("\n[", 1)[0]
    globs = json.loads(re.search(r"(?m)^service = (\[.*?\])", table).group(1))  # (no tomllib on Python 3.10)
    for path in STATIC.iterdir():
        assert any(fnmatch(str(path.relative_to(ROOT / "service")), g) for g in globs), f"{path.name} not shipped"


def test_viewer_page_loads_nothing_from_outside(client):
    r = client.get("/viewer")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    sources = re.findall(r'<(?:script|link)[^>]*(?:src|href)="([^"]+)"', r.text)
    assert "/viewer/plotly.min.js" in sources
    assert all(s.startswith("/") or s.startswith("data:") for s in sources), sources
    assert "http://" not in r.text and "https://" not in r.text


def test_plotly_bundle_is_the_one_the_plotly_package_ships(client):
    shipped = viewer.plotly_bundle_path()
    assert shipped is not None and shipped.name == "plotly.min.js" and "plotly" in shipped.parts
    plain = client.get("/viewer/plotly.min.js", headers={"accept-encoding": "identity"})
    assert plain.status_code == 200 and plain.headers["content-type"].startswith("text/javascript")
    assert plain.content == shipped.read_bytes()
    zipped = client.get("/viewer/plotly.min.js", headers={"accept-encoding": "gzip"})
    assert zipped.headers["content-encoding"] == "gzip" and zipped.content == shipped.read_bytes()  # decoded
    assert len(zipped.headers["content-length"]) and int(zipped.headers["content-length"]) < len(plain.content) / 2
    cached = client.get("/viewer/plotly.min.js", headers={"if-none-match": plain.headers["etag"]})
    assert cached.status_code == 304


def test_viewer_examples_route(client):
    assert client.get("/viewer/examples.json").json() == readme_examples()


def test_viewer_example_out_of_range_is_a_422_naming_it(client):
    for bad in (0, len(EXAMPLES) + 1):
        r = client.get(f"/viewer?example={bad}")
        assert r.status_code == 422 and r.headers["content-type"].startswith("application/problem+json")
        assert r.json()["pointer"] == "/example"
    assert client.get("/viewer?example=x").json()["pointer"] == "/example"
    assert client.get(f"/viewer?example={len(EXAMPLES)}").status_code == 200


def test_readme_shows_the_viewer_screenshot():
    text = README.read_text()
    images = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", text)
    assert images, "README has no picture"
    shot = ROOT / images[0]
    assert shot.parent == STATIC and shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_grid_has_the_maximum_velocity_curve_for_toppra_only(client):
    line = {"waypoints": [[0.0], [1.0]], "limits": {"velocity": 0.7, "acceleration": 2.0}, "include_grid": True}
    grid = client.post("/v1/trajectories", json=line).json()["grid"]
    assert len(grid["s_dot_max"]) == len(grid["s"]) == len(grid["s_dot"])
    assert all(sd <= m * (1 + 1e-9) for sd, m in zip(grid["s_dot"], grid["s_dot_max"], strict=True))
    assert all(abs(m - 0.7) <= 1e-12 for m in grid["s_dot_max"])  # |q'| = 1 on a one-joint line
    jerk = client.post("/v1/trajectories", json={**line, "objective": "jerk", "gridpoints": 11})
    assert jerk.status_code == 200, jerk.text
    assert "s_dot_max" not in jerk.json()["grid"]
    assert "grid" not in client.post("/v1/trajectories", json={**line, "include_grid": False}).json()


def main() -> None:  # pragma: no cover - run by hand after changing a README example
    EXAMPLES_FILE.write_text("[\n" + ",\n".join(json.dumps(e) for e in readme_examples()) + "\n]\n")
    print(f"wrote {len(EXAMPLES)} examples to {EXAMPLES_FILE}")


if __name__ == "__main__":
    main()

