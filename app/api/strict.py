"""Strict JSON numbers and booleans for request bodies: pydantic's lax mode reads `true` as 1, `2000.0` or "2000"
as 2000 and 1 as true; the API refuses each of them with a 422 naming the field (nested models and lists
included), before the body is validated by its model.
"""

import types
from typing import Annotated, Any, Union, get_args, get_origin

from fastapi import Depends, Request
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel

_UNION_TYPES = (Union, types.UnionType)


def _branches(annotation) -> tuple:
    """The alternatives of a union (Optional included), else the annotation itself; Annotated unwrapped."""
    if get_origin(annotation) is Annotated:
        return _branches(get_args(annotation)[0])
    if get_origin(annotation) in _UNION_TYPES:
        return tuple(branch for arg in get_args(annotation) for branch in _branches(arg))
    return (annotation,)


def _scalar_problem(branches: tuple, value) -> str | None:
    """Why `value` is not strictly one of the scalar branches (int, float, bool), or None when it is or when a
    branch is not such a scalar (strings, literals, models, lists: left to the model)."""
    kinds = set(branches) - {type(None)}
    if not kinds or not kinds <= {int, float, bool} or value is None:
        return None
    number = "a valid integer" if int in kinds and float not in kinds else "a valid number"
    if isinstance(value, bool):
        return None if bool in kinds else f"Input should be {number}, not a boolean"
    if isinstance(value, int | float) and not isinstance(value, bool) and kinds == {bool}:
        return "Input should be a valid boolean (true or false), not a number"
    if isinstance(value, float) and float not in kinds:
        return "Input should be a valid integer, not a decimal number"
    if isinstance(value, int | float):
        return None
    return "Input should be a valid boolean (true or false)" if kinds == {bool} else f"Input should be {number}"


def strictness_errors(annotation, value, loc: tuple) -> list[dict]:
    """Validation errors (FastAPI's shape) of `value` against `annotation`, strict for numbers and booleans."""
    errors = []
    branches = _branches(annotation)
    problem = _scalar_problem(branches, value)
    if problem:
        return [{"type": "strict_type", "loc": loc, "msg": problem, "input": value}]
    for branch in branches:
        origin = get_origin(branch)
        if isinstance(branch, type) and issubclass(branch, BaseModel) and isinstance(value, dict):
            for name, field in branch.model_fields.items():
                key = field.alias or name
                if key in value:
                    errors += strictness_errors(field.annotation, value[key], (*loc, key))
        elif origin in (list, tuple, set, frozenset) and isinstance(value, list) and get_args(branch):
            item = get_args(branch)[0]
            for i, element in enumerate(value):
                errors += strictness_errors(item, element, (*loc, i))
        elif origin is dict and isinstance(value, dict) and len(get_args(branch)) == 2:
            for key, element in value.items():
                errors += strictness_errors(get_args(branch)[1], element, (*loc, key))
        if errors:
            return errors
    return errors


def strict_body(model: type[BaseModel]):
    """A route dependency: 422 (naming each field) for a JSON body with a boolean or a string where `model` takes
    a number, a decimal where it takes an integer, or a number where it takes a boolean."""
    async def check(request: Request) -> None:
        try:
            body: Any = await request.json()
        except ValueError:
            return  # not JSON: the body's own validation answers
        errors = strictness_errors(model, body, ("body",))
        if errors:
            raise RequestValidationError(errors)

    return Depends(check)
