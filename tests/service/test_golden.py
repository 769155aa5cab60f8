"""Answers recorded before a restructure, so that it provably changes no behaviour.

Every README example and every request of corner_cases.json is posted and its status, problem
type, pointer and whole body compared with ``golden.json.gz``: equal except timing figures
(``timing_ms``, ``solver.nlp_ms``), problems' ``request_id`` and key order. A change that means to alter an answer
re-records it (``python -m tests.service.test_golden``, reviewed in the diff of the decoded file)
and says why in its commit.

Another CPU (or libm, BLAS) moves the last bits of a float, and some of the answer magnifies them,
so equal here means equal to what rounding can move (seen between an Intel recording and an AMD EPYC
run): numbers to ``REL`` of the largest magnitude of the list they are in (a value near 0 in a list
of large ones moves by the rounding of the large ones), joint jerks to ``REL_JERK`` of theirs (two
divided differences of the solver's answer over stages of 1e-4 s), and the dense check's
sample counts to one sample per ``SAMPLES_REL`` (a sample time that ties a breakpoint to the last
bit is one sample or two). The continuity entries ``position_jump`` / ``velocity_jump`` are compared
as ratios within ``JUMP_ABS``, their place not at all: they measure rounding (1e-16 rad steps) and
matter only against 1.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import math
from pathlib import Path

import pytest
from pydantic import ValidationError

from core.verify import JUMPS
from schemas.batch import BatchResponse
from schemas.profiles import ProfileResponse
from schemas.trajectories import RosJointTrajectory, TrajectoryResponse
from tests.service.test_cartesian_api import CORNER_CASES
from tests.service.test_readme_examples import EXAMPLES

GOLDEN = Path(__file__).with_name("golden.json.gz")
MACHINE_DEPENDENT = {"timing_ms", "nlp_ms", "request_id"}  # request_id: made per request
REL = 1e-9  # the last bits of a float are not behaviour: a library's rounding may move them
REL_JERK = 1e-6
SAMPLES_REL = 1e-3
JUMP_ABS = 1e-2
COUNTS = {"samples"}  # integer counts of the dense check's samples (check, cartesian.max_deviation)


def cases() -> dict[str, tuple[str, dict | None]]:
    out = {f"readme:{e.section}:{digest(e.route, e.body)}": (e.route, e.body) for e in EXAMPLES}
    out.update({f"corner:{name}": ("/v1/trajectories", body) for name, body in sorted(CORNER_CASES.items())})
    return out


def digest(route: str, body: dict | None) -> str:
    return hashlib.sha1(json.dumps([route, body], sort_keys=True).encode()).hexdigest()[:10]


def record(response) -> dict:
    body = response.json()
    entry = {"status": response.status_code, "body": strip(body)}
    if response.status_code >= 400:
        entry["type"], entry["pointer"] = body.get("type"), body.get("pointer")
    return entry


def strip(value):
    if isinstance(value, dict):
        return {k: strip(v) for k, v in value.items() if k not in MACHINE_DEPENDENT}
    if isinstance(value, list):
        return [strip(v) for v in value]
    return value


def differences(golden, actual, where: str = "", scale: float = 0.0) -> list[str]:
    """Where ``actual`` differs from ``golden`` beyond rounding (see the module docstring);
    ``scale`` is the largest magnitude of the list of numbers a number is in."""
    name = where.rsplit("/", 1)[-1]
    if isinstance(golden, dict) and isinstance(actual, dict):
        out = [f"{where}/{k}: missing" for k in golden.keys() - actual.keys()]
        out += [f"{where}/{k}: new" for k in actual.keys() - golden.keys()]
        for k in golden.keys() & actual.keys():
            if name == "worst" and k in JUMPS:
                out += differences(golden[k]["ratio"], actual[k]["ratio"], f"{where}/{k}/ratio")
            else:
                out += differences(golden[k], actual[k], f"{where}/{k}")
        return out
    if isinstance(golden, list) and isinstance(actual, list):
        if len(golden) != len(actual):
            return [f"{where}: {len(actual)} entries, golden {len(golden)}"]
        scale = max(scale, _magnitude(golden))
        return [
            d
            for k, (g, a) in enumerate(zip(golden, actual, strict=True))
            for d in differences(g, a, f"{where}/{k}", scale)
        ]
    number = isinstance(golden, (int, float)) and not isinstance(golden, bool)
    if number and type(actual) is type(golden):
        if isinstance(golden, int) and name not in COUNTS:
            return [] if golden == actual else [f"{where}: {actual!r}, golden {golden!r}"]
        rel = SAMPLES_REL if name in COUNTS else REL_JERK if "/jerks/" in where else REL
        tolerance = JUMP_ABS if any(part in JUMPS for part in where.split("/")) else 0.0
        if math.isclose(golden, actual, rel_tol=rel, abs_tol=max(tolerance, rel * scale, 1e-12)):
            return []
        return [f"{where}: {actual!r}, golden {golden!r}"]
    if golden == actual and type(golden) is type(actual):
        return []
    return [f"{where}: {actual!r:.80}, golden {golden!r:.80}"]


def _magnitude(values: list) -> float:
    """The largest |number| in a (nested) list of numbers, 0 for any other list."""
    flat = [values]
    out = 0.0
    while flat:
        item = flat.pop()
        if isinstance(item, list):
            flat.extend(item)
        elif isinstance(item, (int, float)) and not isinstance(item, bool):
            out = max(out, abs(item))
    return out


GOLDEN_ANSWERS = json.loads(gzip.decompress(GOLDEN.read_bytes())) if GOLDEN.exists() else {}


@pytest.mark.parametrize("name", sorted(cases()))
def test_answers_equal_the_recorded_ones(answers, name):
    assert name in GOLDEN_ANSWERS, f"{name} has no recorded answer: re-record (see the module docstring)"
    route, body = cases()[name]
    wrong = differences(GOLDEN_ANSWERS[name], record(answers.get(route, body)))
    assert not wrong, f"{len(wrong)} differences from the recorded answer:\n" + "\n".join(wrong[:20])


def main() -> None:  # pragma: no cover - run by hand to re-record
    from fastapi.testclient import TestClient

    from service.app import create_app
    from service.settings import Settings
    from tests.service.conftest import MAIN_SETTINGS

    with TestClient(create_app(Settings(**MAIN_SETTINGS)), raise_server_exceptions=False) as client:
        recorded = {}
        for name, (route, body) in cases().items():
            recorded[name] = record(client.get(route) if body is None else client.post(route, json=body))
    GOLDEN.write_bytes(gzip.compress(json.dumps(recorded, sort_keys=True).encode(), mtime=0))
    print(f"recorded {len(recorded)} answers in {GOLDEN} ({GOLDEN.stat().st_size} bytes)")


if __name__ == "__main__":
    main()


@pytest.mark.parametrize("name", sorted(cases()))
def test_answers_match_the_response_models(answers, name):
    """The encoder writes numpy arrays without pydantic: its bodies must be exactly what the models
    (and so OpenAPI) describe, unknown keys forbidden."""
    route, body = cases()[name]
    response = answers.get(route, body)
    if response.status_code != 200 or body is None:
        return
    model = {
        "/v1/trajectories": TrajectoryResponse,
        "/v1/profiles": ProfileResponse,
        "/v1/trajectories/batch": BatchResponse,
    }[route]
    if body.get("format") == "ros":
        model = RosJointTrajectory
    data = response.json()
    model.model_validate(data)
    with pytest.raises(ValidationError, match="extra_forbidden|Extra inputs"):
        model.model_validate({**data, "undocumented": 1})


def test_rounding_passes_and_a_change_of_behaviour_does_not():
    golden = {
        "duration": 1.2345,
        "samples": {"jerks": [[1e4, 0.0]], "accelerations": [[10.0, 1e-3]]},
        "check": {
            "samples": 8855,
            "max_ratio": {"velocity_jump": 1e-9},
            "worst": {"velocity_jump": {"ratio": 1e-9, "time": 0.5, "joint": 1}},
        },
    }
    rounded = {
        "duration": 1.2345 * (1 + 1e-12),
        "samples": {"jerks": [[1e4 + 1e-3, 1e-3]], "accelerations": [[10.0, 1e-3 + 1e-10]]},
        "check": {
            "samples": 8856,
            "max_ratio": {"velocity_jump": 3e-9},
            "worst": {"velocity_jump": {"ratio": 3e-9, "time": 0.1, "joint": 4}},
        },
    }
    assert differences(golden, rounded) == []
    changes = {
        "/duration": {"duration": 1.2345 * (1 + 1e-7)},
        "/samples/jerks/0/0": {"samples": {"jerks": [[1e4 * (1 + 1e-4), 0.0]], "accelerations": [[10.0, 1e-3]]}},
        "/samples/accelerations/0/1": {"samples": {"jerks": [[1e4, 0.0]], "accelerations": [[10.0, 1.1e-3]]}},
        "/check/samples": {"check": {**golden["check"], "samples": 8900}},
        "/check/max_ratio/velocity_jump": {"check": {**golden["check"], "max_ratio": {"velocity_jump": 0.5}}},
    }
    for where, change in changes.items():
        assert [d.split(":")[0] for d in differences(golden, {**golden, **change})] == [where]
    assert differences(golden, {**golden, "check": {**golden["check"], "samples": 8855.0}}) == [
        "/check/samples: 8855.0, golden 8855"]  # a count that became a float is a change
