"""POST /v1/trajectories/batch: each item answered as POST /v1/trajectories answers it alone, in
order; the batch a 422 only for its own shape and count; its byte cap and time bound.

The item-by-item comparison runs on the shared app; the bounds on an app of one worker, a queue of
one, a 0.5 s solve budget, a 1 s batch bound and a byte cap of 3.5 small answers.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from fastapi.testclient import TestClient

from schemas.batch import BatchResponse
from service.app import create_app
from service.settings import Settings

PROBLEM = "application/problem+json"
P0, P1 = [0, 0, 0, -1.5, 0, 1.5, 0], [0.5, 0.3, 0, -1.2, 0, 1.6, 0.4]
PANDA = {"robot": "panda", "waypoints": [P0, P1, [0.8, 0.1, -0.3, -1.6, 0.2, 1.9, 0.9]],
         "limits": {"acceleration": 5.0, "torque": "model"}, "sample_period": 0.1}
SMALL = {"waypoints": [[0, 0], [1, 0.5]], "limits": {"velocity": 1.0, "acceleration": 2.0}, "sample_period": 0.1}
# TOPP-RA on 150 waypoints to a tolerance of 1e-5: ~8 s here, far beyond the bounds of the small app
# (a CasADi request that slow is refused before solving, by its predicted cost).
_rng = np.random.default_rng(0)
SLOW = {"robot": "panda", "waypoints": (np.array(P0) + np.cumsum(_rng.uniform(-0.05, 0.05, (150, 7)), axis=0)
                                        ).round(4).tolist(), "tolerance": 1e-5}

ITEMS = {
    "panda": PANDA,
    "small": SMALL,
    "ros": {**SMALL, "format": "ros"},
    "negative limit": {"waypoints": [[0], [1]], "limits": {"velocity": -1}},
    "ragged waypoints": {"waypoints": [[0, 0], [1, None]], "limits": {"velocity": 1}},
    "unknown field": {**SMALL, "sample_perod": 0.1},
    "not an object": 5,
    "infeasible": {"robot": "panda", "waypoints": [P0, P1], "limits": {"torque": [1] * 7}},
    "over a cap": {**SMALL, "gridpoints": 30_000},
}


def without_timing(body: dict) -> dict:
    return {k: v for k, v in body.items() if k != "timing_ms"}


def without_id(problem: dict) -> dict:
    return {k: v for k, v in problem.items() if k != "request_id"}


def post_batch(client, items: list, **kw):
    r = client.post("/v1/trajectories/batch", json={"requests": items}, **kw)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("application/json")
    data = r.json()
    BatchResponse.model_validate(data)
    assert len(data["results"]) == len(items)
    return r, data["results"]


def test_each_item_is_answered_as_it_would_be_alone_in_order(client):
    rid = "batch-1"
    r, results = post_batch(client, list(ITEMS.values()), headers={"X-Request-ID": rid})
    assert r.headers["x-request-id"] == rid
    for (name, item), result in zip(ITEMS.items(), results, strict=True):
        alone = client.post("/v1/trajectories", json=item)
        assert result["status"] == alone.status_code, (name, result)
        if alone.status_code == 200:
            assert set(result) == {"status", "body"}, name
            if item.get("format") == "ros":
                assert result["body"] == alone.json(), name
            else:
                assert without_timing(result["body"]) == without_timing(alone.json()), name
                assert set(result["body"]["timing_ms"]) == {"solve", "verify", "worker", "total"}
        else:
            assert alone.headers["content-type"].startswith(PROBLEM)
            assert set(result) == {"status", "problem"}, name
            assert without_id(result["problem"]) == without_id(alone.json()), name
            assert result["problem"]["request_id"] == rid
    pointers = {name: result.get("problem", {}).get("pointer") for name, result in zip(ITEMS, results, strict=True)}
    assert pointers["negative limit"] == "/limits/velocity"  # relative to the item
    assert pointers["ragged waypoints"] == "/waypoints/1/1"
    assert pointers["not an object"] == ""
    assert results[-1]["problem"]["type"] == "/problems/cap-exceeded"


@pytest.mark.parametrize("body, pointer", [
    ({}, "/requests"),
    ({"requests": []}, "/requests"),
    ({"requests": {"waypoints": [[0], [1]]}}, "/requests"),
    ({"requests": [SMALL], "format": "ros"}, "/format"),
    ({"requests": [SMALL] * 33}, "/requests"),  # over TOPP_MAX_BATCH (32)
])
def test_the_batch_itself_is_422_only_for_its_own_shape_and_count(client, body, pointer):
    r = client.post("/v1/trajectories/batch", json=body)
    assert r.status_code == 422 and r.headers["content-type"].startswith(PROBLEM), r.text
    problem = r.json()
    assert problem["pointer"] == pointer and problem["instance"] == "/v1/trajectories/batch"
    if len(body.get("requests", [])) == 33:
        assert problem["type"] == "/problems/cap-exceeded" and "TOPP_MAX_BATCH" in problem["detail"]


def test_batch_log_line_and_metrics_count_the_items(client):
    bad = ITEMS["negative limit"]
    before = _problems(client)
    post_batch(client, [SMALL, bad, bad])
    assert _problems(client) == before + 2


def _problems(client) -> float:
    for line in client.get("/metrics").text.splitlines():
        if line.startswith('topp_problems_total{type="invalid-input"}'):
            return float(line.rsplit(" ", 1)[1])
    return 0.0


# --------------------------------------------------------------------------------------------------
# The batch's own bounds (one worker, no queue)
# --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def bounded(client):
    small_bytes = len(client.post("/v1/trajectories", json=SMALL).content)
    settings = Settings(workers=1, max_queue=1, solve_timeout_s=0.5, batch_timeout_s=1.0,
                        max_batch_bytes=int(3.5 * small_bytes))
    with TestClient(create_app(settings), raise_server_exceptions=False) as c:
        yield c


def test_a_batch_larger_than_the_queue_does_not_saturate_the_pool_itself(bounded, wait_ready):
    wait_ready(bounded)
    # One worker and a queue of one: alone, a third request at once is 503; a batch's items wait their turn.
    _, results = post_batch(bounded, [{**SMALL, "sample_period": period} for period in (0.2, 0.3, 0.4)])
    assert [r["status"] for r in results] == [200, 200, 200]


def test_answers_past_the_byte_cap_are_422_cap_exceeded_from_the_crossing_item_on(bounded, wait_ready):
    wait_ready(bounded)
    _, results = post_batch(bounded, [SMALL] * 5)
    assert [r["status"] for r in results] == [200, 200, 200, 422, 422]
    for r in results[3:]:
        assert r["problem"]["type"] == "/problems/cap-exceeded" and r["problem"]["pointer"] == ""
        assert "TOPP_MAX_BATCH_BYTES" in r["problem"]["detail"]


def test_each_item_has_the_solve_budget_and_the_batch_a_bound_of_its_own(bounded, wait_ready):
    wait_ready(bounded)
    started = time.monotonic()
    _, results = post_batch(bounded, [SLOW, SLOW, SMALL])
    elapsed = time.monotonic() - started
    types = [r["problem"]["type"] for r in results]
    # the first ran out of its own 0.5 s budget, as alone; the others out of the batch's 1 s
    assert [r["status"] for r in results] == [504, 504, 504]
    assert types == ["/problems/solve-timeout", "/problems/batch-timeout", "/problems/batch-timeout"]
    assert "TOPP_BATCH_TIMEOUT_S" in results[2]["problem"]["detail"]
    assert elapsed < 1.0 + 2.0  # the bound, the slack for a job waiting for a worker, and margin


def test_an_unexpected_error_in_one_item_is_that_items_500_only(client, monkeypatch):
    """A bug met by one item (here: its size check raising) is logged and answered as that item's
    500; the batch and its other items are answered as usual."""
    from service.routes import batch

    checked = batch.check_sizes

    def failing_for_two_joints(req, budget):
        if len(req.waypoints[0]) == 2:
            raise RuntimeError("a bug")
        return checked(req, budget)

    monkeypatch.setattr(batch, "check_sizes", failing_for_two_joints)
    _, results = post_batch(client, [PANDA, SMALL])
    assert [r["status"] for r in results] == [200, 500]
    assert results[1]["problem"]["type"] == "/problems/internal"
