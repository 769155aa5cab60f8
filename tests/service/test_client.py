"""service.client against the shared app (TestClient is an httpx.Client), and against canned
answers (httpx.MockTransport) for what this server does not do: batch, 503, newer fields."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

import service.client
from service.client import Client, Problem, Profile, Robot, RosTrajectory, Trajectory
from tests.service.test_readme_examples import EXAMPLES, README_DOC

ROOT = Path(__file__).resolve().parents[2]
PLANNER = {"waypoints": [[0, 0], [0.5, 0.2], [1.0, 0.0]], "limits": {"velocity": 1.0, "acceleration": 2.0},
           "sample_count": 5}
INFEASIBLE = next(e.body for e in EXAMPLES if e.section == "Errors")


def test_importing_the_client_imports_no_solver():
    heavy = "('toppra', 'casadi', 'pinocchio', 'numpy', 'fastapi')"
    code = (f"import service.client, sys; assert not any(m in sys.modules for m in {heavy}), "
            f"sorted(m for m in sys.modules if m.split('.')[0] in {heavy})")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


def test_solve_profile_and_robots_against_the_service(client):
    topp = Client(http=client)
    answer = topp.solve(PLANNER)
    assert isinstance(answer, Trajectory) and answer.duration > 0
    assert len(answer.samples.time) == 5 and len(answer.samples.positions[0]) == 2
    assert answer.check["feasible"] is True and "velocity" in answer.limits_applied
    assert answer.raw["path_deviation"]["max"] > 0  # a field the dataclass does not declare is kept in raw
    ros = topp.solve_ros(PLANNER)
    assert isinstance(ros, RosTrajectory) and len(ros.points) == 5 and ros.joint_names == ["joint1", "joint2"]
    profile = topp.profile({"profile": "cubic", "start": [0.0], "goal": [1.0], "duration": 2.0})
    assert isinstance(profile, Profile) and profile.duration == 2.0 and len(profile.coefficients) == 1
    robots = topp.robots()
    assert "panda" in {r.name for r in robots} and all(isinstance(r, Robot) for r in robots)
    panda = topp.robot("panda")
    assert panda.dof == 7 and len(panda.effort_limit) == 7


def test_a_problem_carries_type_detail_pointer_and_status(client):
    topp = Client(http=client)
    with pytest.raises(Problem) as invalid:
        topp.solve({**PLANNER, "limits": {"velocity": [1.0, -1.0]}})
    p = invalid.value
    assert (p.status, p.type, p.pointer) == (422, "/problems/invalid-input", "/limits/velocity/1")
    assert p.errors[0]["pointer"] == "/limits/velocity/1" and "greater than 0" in p.detail
    with pytest.raises(Problem) as infeasible:
        topp.solve(INFEASIBLE)
    assert infeasible.value.type == "/problems/infeasible" and infeasible.value.details["joint"] == "panda_joint4"
    with pytest.raises(Problem) as unknown:
        topp.robot("no such robot")
    assert (unknown.value.status, unknown.value.type) == (404, "/problems/not-found")
    answered, refused = topp.batch([PLANNER, {**PLANNER, "limits": {"velocity": [1.0, -1.0]}}])
    assert answered.duration > 0
    assert isinstance(refused, Problem) and (refused.status, refused.pointer) == (422, "/limits/velocity/1")


def canned(*answers: httpx.Response) -> tuple[Client, list[httpx.Request]]:
    """A client whose server answers ``answers`` in turn; the requests it sent."""
    sent, queue = [], list(answers)

    def handle(request: httpx.Request) -> httpx.Response:
        sent.append(request)
        return queue.pop(0)

    return Client(http=httpx.Client(base_url="http://topp", transport=httpx.MockTransport(handle))), sent


TRAJECTORY = {"objective": "time", "duration": 1.5, "joint_names": ["j1"],
              "samples": {"time": [0, 1.5], "positions": [[0], [1]], "velocities": [[0], [0]],
                          "accelerations": [[1], [-1]], "jerks": [[0], [0]], "effort_density": [[0], [0]]},
              "check": {"feasible": True}, "waypoint_times": [0, 1.5], "from_a_newer_server": {"x": 1}}
SATURATED = {"type": "/problems/saturated", "title": "All solver workers are busy", "status": 503,
             "detail": "worker pool saturated; retry after 0 s"}


def test_newer_fields_are_ignored_and_kept_in_raw():
    topp, _ = canned(httpx.Response(200, json=TRAJECTORY))
    answer = topp.solve({"waypoints": [[0], [1]]})
    assert answer.duration == 1.5 and answer.samples.positions == [[0], [1]]
    assert answer.raw["from_a_newer_server"] == {"x": 1}


def test_batch_answers_in_order_with_a_problem_per_failed_request():
    problem = {"type": "/problems/infeasible", "status": 422, "detail": "no", "pointer": "/limits/torque"}
    topp, sent = canned(httpx.Response(200, json={"results": [{"status": 200, "body": TRAJECTORY},
                                                             {"status": 422, "problem": problem}]}))
    first, second = topp.batch([{"waypoints": [[0], [1]]}, {"waypoints": [[0], [2]]}])
    assert isinstance(first, Trajectory) and isinstance(second, Problem) and second.pointer == "/limits/torque"
    assert json.loads(sent[0].content) == {"requests": [{"waypoints": [[0], [1]]}, {"waypoints": [[0], [2]]}]}
    assert sent[0].url.path == "/v1/trajectories/batch"


def test_503_is_retried_after_retry_after_when_asked():
    busy = httpx.Response(503, json=SATURATED, headers={"Retry-After": "0"})
    topp, sent = canned(busy, httpx.Response(200, json=TRAJECTORY))
    topp.retries = 2
    assert topp.solve({"waypoints": [[0], [1]]}).duration == 1.5 and len(sent) == 2
    topp, sent = canned(busy)  # retries=0, the default: the 503 is the caller's
    with pytest.raises(Problem) as saturated:
        topp.solve({"waypoints": [[0], [1]]})
    assert (saturated.value.status, saturated.value.retry_after, len(sent)) == (503, 0.0, 1)
    topp, sent = canned(busy, busy)
    topp.retries = 1
    with pytest.raises(Problem):
        topp.solve({"waypoints": [[0], [1]]})
    assert len(sent) == 2


def test_a_non_problem_error_body_still_raises_a_problem():
    topp, _ = canned(httpx.Response(502, text="<html>bad gateway</html>"))
    with pytest.raises(Problem) as failed:
        topp.robots()
    assert failed.value.status == 502 and "bad gateway" in failed.value.detail


def test_the_readme_example_runs(client, monkeypatch, capsys):
    code = re.search(r"```python\n(.*?)```", README_DOC.section("Python client"), re.S).group(1)
    assert 'Client("http://localhost:8000"' in code
    real = service.client.Client
    monkeypatch.setattr(service.client, "Client", lambda url, **kw: real(http=client, **kw))  # the shared app
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert re.match(r"\d+\.\d{4} s 1\.0", out[0]), out[0]  # duration, acceleration on its limit
    assert out[1].startswith("panda_joint1 {'sec': 0")
    assert out[2] == "422 /problems/infeasible /limits/torque panda_joint4"


def test_without_orjson_the_client_decodes_with_the_standard_library():
    # The client may be copied where only httpx is installed; answers and problems decode the same.
    code = (
        "import sys; sys.modules['orjson'] = None\n"
        "import httpx, service.client as c\n"
        "answers = [httpx.Response(200, json={'robots': []}),\n"
        "           httpx.Response(404, json={'type': '/problems/not-found', 'title': 'Not Found', 'status': 404})]\n"
        "t = httpx.MockTransport(lambda request: answers.pop(0))\n"
        "topp = c.Client(http=httpx.Client(base_url='http://topp', transport=t))\n"
        "assert topp.robots() == []\n"
        "try:\n"
        "    topp.robot('x')\n"
        "except c.Problem as p:\n"
        "    assert (p.status, p.type) == (404, '/problems/not-found'), p\n"
        "else:\n"
        "    raise AssertionError('no Problem')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


def test_a_large_answer_decodes_to_the_same_values_as_the_standard_library():
    samples = {"time": [i / 100 for i in range(2000)], "positions": [[i * 1e-3, -0.1 * i] for i in range(2000)]}
    body = {**TRAJECTORY, "samples": {**TRAJECTORY["samples"], **samples}}
    topp, _ = canned(httpx.Response(200, content=json.dumps(body).encode()))
    assert topp.solve({"waypoints": [[0], [1]]}).raw == json.loads(json.dumps(body))
