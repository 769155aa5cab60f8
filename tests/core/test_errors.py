"""core.errors: typed errors keep message, field and details through pickling (the worker pool
sends them from spawned processes)."""

from __future__ import annotations

import multiprocessing
import pickle
from concurrent.futures import ProcessPoolExecutor

import pytest

from core.errors import BudgetExceeded, Infeasible, InvalidInput, SolverFailed, ToppError
from core.paths import JointPath
from core.robots import load_builtin

ERRORS = [
    InvalidInput("waypoints[3] repeats waypoints[2]", field=("waypoints", 3)),
    InvalidInput("limit of joint 1 must be positive", field=["limits", "torque", 1], joint=1, value=-2.0),
    Infeasible(
        "torque limit of j2 is below the load",
        field=("limits", "torque"),
        limit="torque",
        joint="j2",
        s=0.25,
        value=12.5,
        bound=10.0,
    ),
    Infeasible("cannot stop", field=("end_path_velocity",), limit="controllability", s=1.0, joint=None),
    SolverFailed("toppra found no parameterisation", status="toppra-failed"),
    BudgetExceeded("too many stages", budget="stages", value=20001),
    ToppError("plain"),
]


@pytest.mark.parametrize("error", ERRORS, ids=lambda e: type(e).__name__)
@pytest.mark.parametrize("protocol", [2, pickle.HIGHEST_PROTOCOL])
def test_pickle_round_trip_keeps_everything(error, protocol):
    copy = pickle.loads(pickle.dumps(error, protocol=protocol))
    assert type(copy) is type(error)
    assert copy is not error
    assert copy.message == error.message
    assert str(copy) == str(error) == error.message
    assert copy.field == error.field
    assert copy.details == error.details
    assert copy.args == error.args


def test_field_is_a_tuple_and_details_are_the_keywords():
    error = InvalidInput("bad", field=["limits", "velocity", 2], joint="j3", value=0.0)
    assert error.field == ("limits", "velocity", 2)
    assert error.details == {"joint": "j3", "value": 0.0}
    assert InvalidInput("no field").field is None
    assert InvalidInput("no field").details == {}


def test_hierarchy():
    for cls in (InvalidInput, Infeasible, SolverFailed, BudgetExceeded):
        assert issubclass(cls, ToppError) and issubclass(cls, Exception)
    with pytest.raises(ToppError):
        raise Infeasible("x", limit="velocity")


def _raised_in_a_spawned_process(pool, fn, *args):
    future = pool.submit(fn, *args)
    with pytest.raises(ToppError) as err:
        future.result(timeout=60)
    return err.value


def test_errors_raised_in_a_spawned_process_arrive_intact():
    # One spawned process for both calls: each spawn imports the solver stack anew.
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
        robot_error = _raised_in_a_spawned_process(pool, load_builtin, "r2d2")
        path_error = _raised_in_a_spawned_process(pool, JointPath, [[0.0, 1.0], [0.5, 0.5], [0.5, 0.5]])
    assert type(robot_error) is InvalidInput
    assert robot_error.field == ("robot",)
    assert robot_error.details == {"robot": "r2d2"}
    assert "r2d2" in robot_error.message

    assert type(path_error) is InvalidInput
    assert path_error.field == ("waypoints", 2)
