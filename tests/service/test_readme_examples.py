"""Every example request of README.md, posted through the real app, answers what the README says.

The README is parsed, not copied: every ``curl ... localhost:8000/ROUTE ... -d '{...}'`` in a
```sh block is a request. A ```json block that follows such a block holds its answers, one JSON
value per request in order ("abridged": ``"..."`` stands for the rest of a list or object, arrays
are cut, numbers rounded). Each answer is compared with the live response: the status (the quoted
``status``, else 200), strings, booleans and nulls exactly, numbers to the precision they are
quoted with (half a unit in the last quoted digit), list prefixes and suffixes around ``"..."``.
Requests without a quoted answer must answer 200. Every 200 must carry ``check.feasible: true``.
Timing figures (``timing_ms``, ``solver.nlp_ms``) depend on the machine and are not compared;
solver counts (samples, IPOPT iterations, grid sizes) are compared to 5%.

The measured screw-vs-decoupled table of "Task-space paths" is recomputed from its own request.
"""

from __future__ import annotations

import copy
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[2] / "README.md"
PROBLEM = "application/problem+json"
ELLIPSIS = "..."
MACHINE_DEPENDENT = {"timing_ms", "nlp_ms", "request_id"}  # present in answers, never compared
# Counts a solver arrives at (IPOPT iterations, grid and sample sizes): a library release may move
# them by a few without the README being wrong; compared to COUNT_TOLERANCE (relative).
SOLVER_COUNTS = {"samples", "nlp_iterations", "gridpoints", "ik_points"}
COUNT_TOLERANCE = 0.05


class Quoted(float):
    """A number as the README writes it: its value and the precision of its text."""

    def __new__(cls, text: str):
        self = super().__new__(cls, float(text))
        mantissa, _, exponent = text.lower().partition("e")
        decimals = len(mantissa.partition(".")[2])
        self.text = text
        self.half_unit = 0.5 * 10.0 ** (int(exponent or 0) - decimals)
        return self


@dataclass
class Example:
    section: str
    route: str
    body: dict | None  # None: a GET
    answer: object = None  # the quoted answer, or None
    has_answer: bool = False

    @property
    def id(self) -> str:
        return f"{self.section}:{self.route}:{json.dumps(self.body, sort_keys=True)[:60]}"


@dataclass
class Readme:
    examples: list[Example] = field(default_factory=list)
    text: str = ""

    def section(self, title: str) -> str:
        parts = re.split(r"(?m)^## ", self.text)
        for part in parts:
            if part.startswith(title + "\n"):
                return part
        raise AssertionError(f"README has no section '## {title}'")


FENCE = re.compile(r"(?ms)^```(\w*)\n(.*?)^```")
CURL = re.compile(r"curl\s.*?localhost:8000(/[^\s']+)(.*?)(?=\ncurl\s|\Z)", re.S)
BODY = re.compile(r"-d\s+'(.*?)'", re.S)


def parse_json_values(text: str) -> list:
    """The JSON values of a block, one after another (an answer block may hold several)."""
    decoder = json.JSONDecoder(parse_float=Quoted)
    values, i = [], 0
    while True:
        while i < len(text) and text[i].isspace():
            i += 1
        if i == len(text):
            return values
        value, i = decoder.raw_decode(text, i)
        values.append(value)


def parse_readme(text: str) -> Readme:
    readme = Readme(text=text)
    last_requests: list[Example] | None = None
    for match in FENCE.finditer(text):
        lang, block = match.group(1), match.group(2)
        heading = re.findall(r"(?m)^## (.+)$", text[: match.start()])
        section = heading[-1] if heading else "top"
        if lang == "sh":
            commands = "\n".join(line for line in block.splitlines() if not line.lstrip().startswith("#"))
            requests = []
            for curl in CURL.finditer(commands):
                bodies = BODY.findall(curl.group(2))
                assert len(bodies) <= 1, f"one -d per curl: {curl.group(0)[:80]}"
                requests.append(Example(section, curl.group(1), json.loads(bodies[0]) if bodies else None))
            assert len(requests) == commands.count("curl "), f"a curl in '{section}' was not understood"
            readme.examples += requests
            last_requests = requests or None
        elif lang == "json":
            assert last_requests is not None, f"a json block in '{section}' does not follow example requests"
            answers = parse_json_values(block)
            assert len(answers) == len(last_requests), (
                f"'{section}': {len(answers)} quoted answers for {len(last_requests)} requests")
            for example, answer in zip(last_requests, answers, strict=True):
                example.answer, example.has_answer = answer, True
            last_requests = None
        else:
            last_requests = None
    return readme


def mismatches(quoted, actual, where: str = "") -> list[str]:
    """Where an abridged quoted answer disagrees with the actual one (empty: it agrees)."""
    if quoted == ELLIPSIS:
        return []
    if isinstance(quoted, dict):
        if not isinstance(actual, dict):
            return [f"{where}: quoted an object, got {actual!r:.80}"]
        out = []
        for key, value in quoted.items():
            if key == ELLIPSIS:
                continue
            if key not in actual:
                out.append(f"{where}/{key}: missing from the answer")
            elif key in SOLVER_COUNTS and isinstance(value, int) and isinstance(actual[key], int):
                if abs(actual[key] - value) > COUNT_TOLERANCE * abs(value):
                    out.append(f"{where}/{key}: quoted {value}, got {actual[key]} (beyond {COUNT_TOLERANCE:.0%})")
            elif key not in MACHINE_DEPENDENT:
                out += mismatches(value, actual[key], f"{where}/{key}")
        return out
    if isinstance(quoted, list):
        if not isinstance(actual, list):
            return [f"{where}: quoted a list, got {actual!r:.80}"]
        if ELLIPSIS in quoted:
            cut = quoted.index(ELLIPSIS)
            head, tail = quoted[:cut], quoted[cut + 1:]
            if ELLIPSIS in tail:
                return [f"{where}: two '...' in one list"]
            if len(actual) < len(head) + len(tail):
                return [f"{where}: {len(actual)} entries, fewer than quoted"]
            # head: a prefix of actual (zip stops at the end of head); tail: its last len(tail) entries
            pairs = list(zip(head, actual, strict=False)) + list(
                zip(tail, actual[len(actual) - len(tail):], strict=True)
            )
            offsets = list(range(len(head))) + list(range(len(actual) - len(tail), len(actual)))
        else:
            if len(actual) != len(quoted):
                return [f"{where}: {len(actual)} entries, quoted {len(quoted)}"]
            pairs, offsets = list(zip(quoted, actual, strict=True)), list(range(len(quoted)))
        out = []
        for k, (q, a) in zip(offsets, pairs, strict=True):
            out += mismatches(q, a, f"{where}/{k}")
        return out
    if isinstance(quoted, bool) or quoted is None or isinstance(quoted, str):
        if quoted == actual and type(quoted) is type(actual):
            return []
        return [f"{where}: quoted {quoted!r}, got {actual!r}"]
    if isinstance(quoted, (int, float)):
        if isinstance(actual, bool) or not isinstance(actual, (int, float)):
            return [f"{where}: quoted {quoted!r}, got {actual!r}"]
        if isinstance(quoted, Quoted):
            tol, text = quoted.half_unit, quoted.text
        else:  # an integer: exact against an integer, to the unit against a float
            tol, text = (0.0 if isinstance(actual, int) else 0.5), str(quoted)
        tol += 1e-12 * abs(actual)  # the last bits of a 17-digit float are not a documented figure
        return [] if abs(actual - quoted) <= tol else [f"{where}: quoted {text}, got {actual!r}"]
    return [f"{where}: cannot compare {quoted!r}"]


try:
    README_DOC, PARSE_ERROR = parse_readme(README.read_text()), None
except AssertionError as exc:  # reported by the first test, not as a collection error
    README_DOC, PARSE_ERROR = Readme(text=README.read_text()), str(exc)
EXAMPLES = README_DOC.examples


def test_the_readme_examples_are_found():
    assert PARSE_ERROR is None, PARSE_ERROR
    sections = {e.section for e in EXAMPLES}
    assert {"Example: a Panda through three waypoints", "Task-space paths", "Profiles", "Objectives",
            "Batches", "Errors"} <= sections
    routes = {e.route for e in EXAMPLES}
    assert routes == {"/v1/trajectories", "/v1/profiles", "/v1/trajectories/batch"}
    objectives = {e.body.get("objective", "time") for e in EXAMPLES if e.route == "/v1/trajectories"}
    assert objectives == {"time", "jerk", "energy"}
    # issue 4: one example each of jerk, energy and jerk-limited time
    assert any(e.route == "/v1/trajectories" and e.body.get("objective", "time") == "time"
               and "jerk" in e.body.get("limits", {}) for e in EXAMPLES)
    assert any("cartesian" in e.body for e in EXAMPLES)  # issue 5
    assert sum(e.has_answer for e in EXAMPLES) >= 6
    assert any(e.has_answer and e.answer.get("status", 200) >= 400 for e in EXAMPLES)


@pytest.mark.parametrize("example", EXAMPLES, ids=[e.id for e in EXAMPLES])
def test_readme_example_answers_as_documented(answers, example):
    response = answers.get(example.route, example.body)
    expected_status = example.answer.get("status", 200) if example.has_answer else 200
    assert response.status_code == expected_status, response.text[:2000]
    data = response.json()
    if expected_status >= 400:
        assert response.headers["content-type"].startswith(PROBLEM)
    elif example.route in ("/v1/trajectories", "/v1/profiles") and example.body.get("format") != "ros":
        assert data["check"]["feasible"] is True  # (the ROS shape has no check: a 200 passed it)
    if example.has_answer:
        wrong = mismatches(example.answer, data)
        assert not wrong, "README answer is stale:\n" + "\n".join(wrong)


def _screw_table() -> tuple[list[dict], list[float]]:
    """Rows of the screw-vs-decoupled table and the second pose's quaternion named above it."""
    section = README_DOC.section("Task-space paths")
    quaternion = re.search(r'`"orientation": (\[[^\]]*\])` for the second pose', section)
    assert quaternion, "the table's second-pose quaternion is not named"
    rows = []
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[0] in ("`decoupled`", "`screw`"):
            number = re.compile(r"-?\d+\.\d+")
            rows.append({
                "interpolation": cells[0].strip("`"),
                "middle": [Quoted(x) for x in number.findall(cells[1])],
                "off_line": Quoted(number.findall(cells[2])[0]),
                "end": [Quoted(x) for x in number.findall(cells[3])],
                "duration": Quoted(number.findall(cells[4])[0]),
            })
    return rows, json.loads(quaternion.group(1))


def test_readme_screw_vs_decoupled_table(client):
    rows, quaternion = _screw_table()
    assert [r["interpolation"] for r in rows] == ["decoupled", "screw"]
    base = next(e.body for e in EXAMPLES if e.section == "Task-space paths")
    start = np.array(base["cartesian"]["poses"][0]["position"])
    end = np.array(base["cartesian"]["poses"][1]["position"])
    axis = (end - start) / np.linalg.norm(end - start)
    for row in rows:
        body = copy.deepcopy(base)
        body["cartesian"]["interpolation"] = row["interpolation"]
        body["cartesian"]["poses"][1]["orientation"] = quaternion
        body["sample_period"] = 0.01
        r = client.post("/v1/trajectories", json=body)
        assert r.status_code == 200, r.text[:2000]
        data = r.json()
        assert data["check"]["feasible"] is True
        positions = np.array(data["cartesian"]["positions"])
        off = positions - start
        off_line = np.linalg.norm(off - np.outer(off @ axis, axis), axis=1).max()
        body["sample_period"] = data["duration"] / 2  # samples at 0, T/2 and T: the exact middle
        middle = client.post("/v1/trajectories", json=body).json()
        assert middle["samples"]["time"][1] == pytest.approx(data["duration"] / 2, rel=1e-12)
        wrong = mismatches(
            {"middle": row["middle"], "off_line": row["off_line"], "end": row["end"], "duration": row["duration"]},
            {"middle": middle["cartesian"]["positions"][1], "off_line": float(off_line),
             "end": positions[-1].tolist(), "duration": data["duration"]},
            row["interpolation"],
        )
        assert not wrong, "README screw/decoupled table is stale:\n" + "\n".join(wrong)


# The comparison itself must be able to fail.

def test_mismatches_detects_a_stale_number_and_respects_quoted_precision():
    quoted = parse_json_values('{"duration": 1.0763, "n": 4411, "x": [0.5, "..."], "ok": true}')[0]
    assert mismatches(quoted, {"duration": 1.07626, "n": 4411, "x": [0.50004, 9], "ok": True}) == []
    assert mismatches(quoted, {"duration": 1.07636, "n": 4411, "x": [0.5], "ok": True}) == [
        "/duration: quoted 1.0763, got 1.07636"
    ]
    assert mismatches(quoted, {"duration": 1.0763, "n": 4011, "x": [0.5], "ok": True}) == ["/n: quoted 4411, got 4011"]
    assert mismatches(quoted, {"duration": 1.0763, "n": 4411, "x": [0.56], "ok": True}) == [
        "/x/0: quoted 0.5, got 0.56"
    ]
    assert mismatches(quoted, {"duration": 1.0763, "n": 4411, "x": [0.5], "ok": 1}) == ["/ok: quoted True, got 1"]
    assert mismatches(quoted, {"n": 4411, "x": [0.5], "ok": True}) == ["/duration: missing from the answer"]
    assert mismatches(parse_json_values('{"v": 2.8e-06}')[0], {"v": 2.84e-6}) == []
    assert mismatches(parse_json_values('{"v": 2.8e-06}')[0], {"v": 2.86e-6}) != []
    # solver counts to 5%: 4411 samples read as 4500 is fine, as 4011 is stale
    assert mismatches({"samples": 4411}, {"samples": 4500}) == []
    assert mismatches({"samples": 4411}, {"samples": 4011}) == ["/samples: quoted 4411, got 4011 (beyond 5%)"]


def test_mismatches_abridged_lists_and_objects():
    quoted = parse_json_values('{"names": ["j1", "...", "j7"], "w": {"a": 1.0, "...": "..."}, "s": ["..."]}')[0]
    actual = {"names": ["j1", "j2", "j3", "j7"], "w": {"a": 1.0, "b": 2}, "s": [1, 2], "extra": 0}
    assert mismatches(quoted, actual) == []
    assert mismatches(quoted, dict(actual, names=["j1", "j2", "j6"])) == ["/names/2: quoted 'j7', got 'j6'"]
    assert mismatches(parse_json_values('[1.0, 2.0]')[0], [1.0, 2.0, 3.0]) == [": 3 entries, quoted 2"]
    assert mismatches(parse_json_values('{"timing_ms": {"total": 1.0}}')[0], {"timing_ms": {"total": 99.0}}) == []


def test_parse_pairs_answers_with_requests_in_order():
    text = (
        "## A\n\n```sh\ncurl -s localhost:8000/v1/x -H 'content-type: application/json' -d '{\"a\": 1}'\n"
        "# a comment with curl -d '{\"b\": 2}'\ncurl -s localhost:8000/v1/y \\\n  -d '{\"c\": 3}'\n```\n\n"
        "Answers:\n\n```json\n{\"d\": 1.5}\n{\"status\": 422}\n```\n\n"
        "## B\n\n```sh\ncurl -s localhost:8000/v1/z -d '{}'\n```\n"
    )
    doc = parse_readme(text)
    assert [(e.section, e.route, e.body, e.has_answer) for e in doc.examples] == [
        ("A", "/v1/x", {"a": 1}, True), ("A", "/v1/y", {"c": 3}, True), ("B", "/v1/z", {}, False)]
    assert doc.examples[1].answer == {"status": 422}
    with pytest.raises(AssertionError, match="1 quoted answers for 2 requests"):
        parse_readme(text.replace('{"status": 422}\n', ""))


# The machine-readable contract: GET /openapi.json

UNIT = re.compile(r"(?<![\w/^])(rad|m|s|ms|N m)(?![\w^])|rad/s|m/s|quaternion|dimensionless|count|path units")


def _resolve(spec: dict, schema: dict) -> dict:
    while "$ref" in schema:
        schema = spec["components"]["schemas"][schema["$ref"].rsplit("/", 1)[1]]
    return schema


def _members(spec: dict, schema: dict) -> list[dict]:
    """The alternatives of a property schema (anyOf / oneOf / allOf / items), resolved."""
    schema = _resolve(spec, schema)
    out = [schema]
    for key in ("anyOf", "oneOf", "allOf"):
        for member in schema.get(key, []):
            out += _members(spec, member)
    if "items" in schema:
        out += _members(spec, schema["items"])
    return out


def _request_fields(spec: dict, schema: dict, prefix: str, seen: set) -> list[tuple[str, dict, list[dict]]]:
    """(name, property schema, its resolved members) of every field of a request body, nested ones too."""
    out = []
    for name, prop in _resolve(spec, schema).get("properties", {}).items():
        members = _members(spec, prop)
        out.append((prefix + name, prop, members))
        for member in members:
            if "properties" in member and member.get("title") not in seen:
                out += _request_fields(spec, member, prefix + name + ".", seen | {member.get("title")})
    return out


def test_openapi_lists_every_route_of_the_readme(client):
    spec = client.get("/openapi.json").json()
    routes = README_DOC.section("The API").split("\n\n")
    listed = set(re.findall(r"`(GET|POST) (/[^`]*)`", "\n\n".join(routes)))
    assert {("POST", "/v1/trajectories"), ("POST", "/v1/profiles"), ("GET", "/v1/robots/{name}")} <= listed
    for method, path in listed:
        if path in ("/docs", "/redoc", "/openapi.json"):
            assert client.get(path).status_code == 200
        else:
            assert method.lower() in spec["paths"].get(path, {}), f"{method} {path} not in /openapi.json"
    documented = {(m.upper(), p) for p, ops in spec["paths"].items() for m in ops}
    assert documented <= listed, f"routes missing from the README: {documented - listed}"


@pytest.mark.parametrize("route", ["/v1/trajectories", "/v1/profiles"])
def test_openapi_every_request_field_is_described_with_its_unit(client, route):
    spec = client.get("/openapi.json").json()
    body = spec["paths"][route]["post"]["requestBody"]["content"]["application/json"]["schema"]
    fields = _request_fields(spec, body, "", set())
    assert len(fields) >= 15
    for name, prop, members in fields:
        description = prop.get("description") or next(
            (m.get("description") for m in members if "description" in m), None
        )
        assert description, f"{route} {name} has no description"
        if any(m.get("type") in ("number", "integer") for m in members):
            assert UNIT.search(description), f"{route} {name}: no unit in {description!r}"
    names = {name for name, _, _ in fields}
    if route == "/v1/trajectories":
        assert {"cartesian", "cartesian.poses", "cartesian.tolerance.position", "initial_configuration",
                "limits.cartesian", "limits.cartesian.linear_velocity", "weights", "gridpoints"} <= names


def _table_fields(section: str, header: str) -> set[str]:
    """The backticked names in the first column of the table whose header row starts with ``header``."""
    text = section.split(header, 1)[1].split("\n\n", 1)[0]
    names = set()
    for row in text.splitlines()[1:]:
        first = row.strip().strip("|").split("|")[0]
        names |= set(re.findall(r"`([\w.]+)`", first))
    return names


def test_readme_tables_list_every_request_field(client):
    spec = client.get("/openapi.json").json()
    schemas = {route: spec["paths"][route]["post"]["requestBody"]["content"]["application/json"]["schema"]
               for route in ("/v1/trajectories", "/v1/profiles")}
    trajectory_fields = {n for n, _, _ in _request_fields(spec, schemas["/v1/trajectories"], "", set())}
    api = _table_fields(README_DOC.section("The API"), "| field | unit | meaning |")
    task_space = _table_fields(README_DOC.section("Task-space paths"), "| field | meaning |")
    top = {n for n in trajectory_fields if n.count(".") == 0 or n.startswith("limits.") and n.count(".") == 1}
    assert top - {"limits"} <= api, f"missing from the request table: {top - {'limits'} - api}"
    nested = {n for n in trajectory_fields if n.startswith("cartesian.") and n.count(".") == 1}
    assert nested <= task_space, f"missing from the task-space table: {nested - task_space}"
    profiles = README_DOC.section("Profiles")
    for name, _, _ in _request_fields(spec, schemas["/v1/profiles"], "", set()):
        short = name.rsplit(".", 1)[-1]
        assert f"`{short}`" in profiles or f"`{name}`" in profiles, f"profiles field {name} undocumented"
