"""``topp-service solve`` and ``topp-service plot``, through ``service.cli.main`` in this process
(solve still runs its job in a worker process of its own)."""

from __future__ import annotations

import io
import json
import sys

import pytest

from service.cli import EXIT_OK, EXIT_PROBLEM, EXIT_USAGE, main
from tests.service.test_readme_examples import EXAMPLES

PANDA = next(e.body for e in EXAMPLES if e.section == "Example: a Panda through three waypoints")
INFEASIBLE = next(e.body for e in EXAMPLES if e.section == "Errors")
QUINTIC = {"profile": "quintic", "start": [0.26], "goal": [1.31], "duration": 3.0, "sample_period": 0.5}


def without_timing(body: dict) -> dict:
    return {k: v for k, v in body.items() if k != "timing_ms"}


def stdin(monkeypatch, data: bytes) -> None:
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data)))


def test_solve_writes_the_answer_the_service_gives(answers, tmp_path, capsysbinary):
    request, response = tmp_path / "request.json", tmp_path / "response.json"
    request.write_text(json.dumps(PANDA))
    assert main(["solve", str(request), "-o", str(response)]) == EXIT_OK
    served = answers.get("/v1/trajectories", PANDA).json()
    written = json.loads(response.read_bytes())
    assert without_timing(written) == without_timing(served)
    assert set(written["timing_ms"]) == {"solve", "verify", "worker", "total"}
    assert capsysbinary.readouterr() == (b"", b"")


def test_solve_reads_stdin_and_chooses_profiles_by_shape(answers, monkeypatch, capsysbinary):
    stdin(monkeypatch, json.dumps(QUINTIC).encode())
    assert main(["solve", "-"]) == EXIT_OK
    out, err = capsysbinary.readouterr()
    assert err == b""
    assert without_timing(json.loads(out)) == without_timing(answers.get("/v1/profiles", QUINTIC).json())


@pytest.mark.parametrize("body", [
    {"waypoints": [[0, 0], [1, 0.5]], "limit": {"velocity": 1}},  # validation: "did you mean 'limits'?"
    {"profile": "quintic", "start": [0.26], "goal": [1.31], "duration": -3.0},
    INFEASIBLE,  # a domain error, from the worker
])
def test_a_problem_goes_to_stderr_and_nothing_is_written(answers, body, tmp_path, capsysbinary):
    request, response = tmp_path / "request.json", tmp_path / "response.json"
    request.write_text(json.dumps(body))
    assert main(["solve", str(request), "-o", str(response)]) == EXIT_PROBLEM
    assert not response.exists()
    out, err = capsysbinary.readouterr()
    assert out == b""
    route = "/v1/profiles" if "profile" in body else "/v1/trajectories"
    served = answers.get(route, body).json()
    served.pop("request_id")  # the server's own request id; the command line has no request
    assert json.loads(err) == served  # the service's problem, from the same table


def test_invalid_json_is_the_services_problem(client, monkeypatch, capsysbinary):
    stdin(monkeypatch, b'{"waypoints": ')
    assert main(["solve", "-"]) == EXIT_PROBLEM
    served = client.post("/v1/trajectories", content=b'{"waypoints": ', headers={"content-type": "application/json"})
    served = served.json()
    served.pop("request_id")  # the server's own request id
    assert json.loads(capsysbinary.readouterr().err) == served


def test_the_time_budget_holds(monkeypatch, capsysbinary):
    monkeypatch.setenv("TOPP_SOLVE_TIMEOUT_S", "0.01")  # the Panda solve takes ~0.1 s
    stdin(monkeypatch, json.dumps(PANDA).encode())
    assert main(["solve", "-"]) == EXIT_PROBLEM
    problem = json.loads(capsysbinary.readouterr().err)
    assert (problem["status"], problem["type"]) == (504, "/problems/solve-timeout")


def test_the_caps_hold(monkeypatch, capsysbinary):
    monkeypatch.setenv("TOPP_MAX_WAYPOINTS", "2")
    stdin(monkeypatch, json.dumps(PANDA).encode())  # three waypoints: refused before any worker starts
    assert main(["solve", "-"]) == EXIT_PROBLEM
    problem = json.loads(capsysbinary.readouterr().err)
    assert (problem["type"], problem["pointer"], problem["details"]) == ("/problems/cap-exceeded", "/waypoints",
                                                                         {"cap": 2})


def test_a_body_over_the_cap_is_the_services_413(client, api_settings, monkeypatch, capsysbinary):
    raw = json.dumps({**PANDA, "name": " " * api_settings.max_body_bytes}).encode()
    monkeypatch.setenv("TOPP_MAX_BODY_BYTES", str(api_settings.max_body_bytes))
    stdin(monkeypatch, raw)
    assert main(["solve", "-"]) == EXIT_PROBLEM
    problem = json.loads(capsysbinary.readouterr().err)
    served = client.post("/v1/trajectories", content=raw, headers={"content-type": "application/json"}).json()
    for body in (problem, served):
        body.pop("instance", None)  # the server's route; the command line reads the shape only below the cap
    served.pop("request_id")
    assert problem == served and problem["status"] == 413 and problem["details"] == {"cap": api_settings.max_body_bytes}


def without_item_timing(batch: dict) -> list[dict]:
    return [{**r, "body": without_timing(r["body"])} if "body" in r else r for r in batch["results"]]


BATCH = {"requests": [PANDA, {"waypoints": [[0], [1]], "limits": {"velocity": [1, 2]}}, INFEASIBLE, QUINTIC]}


def test_a_batch_is_answered_as_the_batch_route_answers_it(client, monkeypatch, capsysbinary):
    stdin(monkeypatch, json.dumps(BATCH).encode())
    assert main(["solve", "-"]) == EXIT_OK  # a batch is answered even when items are problems, as over HTTP
    out, err = capsysbinary.readouterr()
    assert err == b""
    written = json.loads(out)
    served = client.post("/v1/trajectories/batch", json=BATCH).json()
    for result in served["results"]:
        if "problem" in result:
            result["problem"].pop("request_id")  # the server's own; the command line has no request
    assert [r["status"] for r in written["results"]] == [200, 422, 422, 422]
    assert without_item_timing(written) == without_item_timing(served)
    assert set(written["results"][0]["body"]["timing_ms"]) == {"solve", "verify", "worker", "total"}


def test_a_batch_keeps_its_bounds(monkeypatch, capsysbinary):
    monkeypatch.setenv("TOPP_MAX_BATCH", "1")
    stdin(monkeypatch, json.dumps({"requests": [PANDA, PANDA]}).encode())
    assert main(["solve", "-"]) == EXIT_PROBLEM
    problem = json.loads(capsysbinary.readouterr().err)
    assert (problem["status"], problem["type"], problem["pointer"]) == (422, "/problems/cap-exceeded", "/requests")
    monkeypatch.setenv("TOPP_MAX_BATCH", "4")
    monkeypatch.setenv("TOPP_MAX_BATCH_BYTES", "100")  # the first answer alone is past it: both refused
    stdin(monkeypatch, json.dumps({"requests": [PANDA, PANDA]}).encode())
    assert main(["solve", "-"]) == EXIT_OK
    results = json.loads(capsysbinary.readouterr().out)["results"]
    assert [(r["status"], r["problem"]["type"]) for r in results] == [(422, "/problems/cap-exceeded")] * 2
    monkeypatch.setenv("TOPP_MAX_BATCH_BYTES", "25000000")
    stdin(monkeypatch, b'{"requests": []}')
    assert main(["solve", "-"]) == EXIT_PROBLEM
    assert json.loads(capsysbinary.readouterr().err)["pointer"] == "/requests"


def test_usage_errors_exit_2(tmp_path, capsys):
    assert main(["solve", str(tmp_path / "missing.json")]) == EXIT_USAGE
    assert "cannot read the request" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exited:
        main(["solve"])  # argparse: the request is missing
    assert exited.value.code == EXIT_USAGE


ANSWER = {  # a small answer as the service gives it (abridged to what plot reads)
    "objective": "time", "duration": 1.0, "joint_names": ["a", "b"],
    "samples": {"time": [0.0, 0.5, 1.0], "positions": [[0, 0], [0.5, 0.2], [1, 0.4]],
                "velocities": [[0, 0], [1, 0.4], [0, 0]], "accelerations": [[2, 0.8], [0, 0], [-2, -0.8]],
                "jerks": [[0, 0], [0, 0], [0, 0]]},
    "waypoint_times": [0.0, 1.0],
    "limits_applied": {"velocity": {"value": [1.0, 1.0], "source": ["request", "request"]}},
    "check": {"feasible": True, "max_ratio": {"velocity": 1.0},
              "worst": {"velocity": {"ratio": 1.0, "time": 0.5, "joint": "a", "value": 1.0, "limit": 1.0}}},
    "grid": {"s": [0, 0.5, 1.1], "s_dot": [0, 1, 0], "s_ddot": [1, -1], "s_dot_max": [1, 1, 1]},
}


# positions only: no limits, check, waypoint times, grid or other samples
LEAN = {"joint_names": ANSWER["joint_names"], "samples": {k: ANSWER["samples"][k] for k in ("time", "positions")}}


def test_plot_draws_the_panels(tmp_path, capsys):
    answer, image = tmp_path / "answer.json", tmp_path / "plot.png"
    answer.write_text(json.dumps(ANSWER))
    assert main(["plot", str(answer), "-o", str(image)]) == EXIT_OK
    assert image.read_bytes().startswith(b"\x89PNG")
    assert capsys.readouterr().err == "topp-service plot: left out: no torque samples in the answer (no robot model)\n"


@pytest.mark.parametrize("suffix, magic", [(".svg", b"<?xml"), (".pdf", b"%PDF")])
def test_plot_format_by_extension_and_says_what_it_leaves_out(tmp_path, capsys, suffix, magic):
    answer, image = tmp_path / "answer.json", tmp_path / f"plot{suffix.upper()}"
    answer.write_text(json.dumps(LEAN))
    assert main(["plot", str(answer), "-o", str(image)]) == EXIT_OK
    assert image.read_bytes().startswith(magic)
    err = capsys.readouterr().err
    for lacking in ("no phase plane", "no limits", "no worst samples", "no waypoint_times", "no velocity samples"):
        assert lacking in err


def test_plot_usage_errors(tmp_path, capsys):
    answer = tmp_path / "answer.json"
    answer.write_text(json.dumps(ANSWER))
    assert main(["plot", str(answer), "-o", str(tmp_path / "plot.gif")]) == EXIT_USAGE
    problem = tmp_path / "problem.json"
    problem.write_text(json.dumps({"type": "/problems/infeasible", "detail": "no"}))
    assert main(["plot", str(problem), "-o", str(tmp_path / "plot.png")]) == EXIT_USAGE
    assert "nothing to plot" in capsys.readouterr().err


@pytest.mark.parametrize("case", ["closed form", "caller grid"])
def test_the_phase_plane_reads_a_sparse_toppra_grid_between_its_points(case):
    """plot.phase_curve on sparse TOPP-RA grids, the closed form of a linear path (3 stages a run,
    constant path acceleration) and a caller's 20 points on a cubic path (linear in s on each stage),
    against the timing's own x(s) (core.trajectory.PathTiming.x_at) at the curve's points; a dense
    grid is drawn as given."""
    import numpy as np

    from core import topp
    from core.limits import Limits
    from core.paths import JointPath
    from service import plot

    q = [[0.0, 0.0], [1.0, 0.2], [1.5, 1.0]]
    limits = Limits.create(2, velocity=1.0, acceleration=2.0)
    if case == "closed form":
        result = topp.time_optimal(JointPath(q, interpolation="linear"), limits)
    else:
        result = topp.time_optimal(JointPath(q), limits, gridpoints=20)
    timing = result.trajectory.timing
    assert timing.s.size < plot.PHASE_POINTS // 16 and (case == "closed form") == np.allclose(timing.du_ds, 0)
    grid = {"s": timing.s.tolist(), "s_dot": timing.s_dot.tolist(), "s_ddot": timing.u_start.tolist(),
            "s_ddot_end": timing.u_end.tolist()}
    s, s_dot = plot.phase_curve(grid)
    assert s.size == 16 * (timing.s.size - 1) + 1 and np.all(np.diff(s) > 0)
    # (x_at reads the end at rest as a rounding above 0: 3e-19)
    np.testing.assert_allclose(s_dot, np.sqrt(timing.x_at(s)), rtol=1e-9, atol=1e-8)
    dense = {**grid, "s": np.linspace(0, 1, 5001).tolist(), "s_dot": np.ones(5001).tolist()}
    assert plot.phase_curve(dense)[0].size == 5001
