"""GET /v1/robots and /v1/robots/{name}: the built-in models, their joints and limits."""

from __future__ import annotations

import functools

from fastapi import APIRouter, HTTPException

from core import robots
from schemas.common import Problem

router = APIRouter(prefix="/v1/robots", tags=["robots"])


@functools.cache
def _describe(name: str) -> dict:
    model = robots.load_builtin(name)
    return {**model.summary(), "description": robots.BUILTIN_ROBOTS[name].description}


def describe_all() -> list[dict]:
    return [_describe(name) for name in robots.builtin_names()]


@router.get("", summary="Built-in robot models")
async def list_robots() -> dict:
    return {"robots": describe_all()}


@router.get(
    "/{name}",
    summary="One built-in robot: joints, dof, position / velocity / effort limits",
    responses={404: {"model": Problem, "description": "no built-in robot of that name"}},
)
async def get_robot(name: str) -> dict:
    if name not in robots.BUILTIN_ROBOTS:
        raise HTTPException(404, f"unknown robot '{name}'; built-in robots are {robots.builtin_names()}")
    return _describe(name)
