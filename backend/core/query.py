"""Query parameters of the hot list endpoints, validated in ONE pydantic call.

FastAPI resolves each declared ``Query()`` parameter on its own at every request (look-up,
per-field model, per-field validation): for the patient list's nine parameters that was about
90 us of its ~750 us of server CPU (py-spy under ``pneumarm bench api``).
``Depends(parse_query(Model))`` gives the same contract with one ``model_validate`` of the
query string:

- the values and constraints are the model's fields (a scalar parameter given twice takes the
  last value, as FastAPI does; unknown parameters are ignored, as before);
- an invalid value is a :class:`fastapi.exceptions.RequestValidationError` with
  ``loc = ("query", <field>)``, so the answer is the app's usual 422 problem+json naming
  ``query.<field>``;
- OpenAPI documents each field as a ``query`` parameter (:func:`query_openapi`, passed as the
  route's ``openapi_extra``), with the schema pydantic generates for it.

Use it for endpoints polled by every open console, not as the general style: plain ``Query()``
parameters stay the clearer choice elsewhere.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from typing import Any, TypeVar

from fastapi import Request
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel, ConfigDict, ValidationError

__all__ = ["QueryModel", "parse_query", "query_openapi"]

M = TypeVar("M", bound="QueryModel")


class QueryModel(BaseModel):
    """Base of a query-parameter model: unknown parameters are ignored, values are frozen."""

    model_config = ConfigDict(extra="ignore", frozen=True)


def parse_query(model: type[M]) -> Callable[[Request], Awaitable[M]]:
    """The dependency that validates the request's query string by ``model`` (see the module
    doc): ``Annotated[Model, Depends(parse_query(Model))]``; document the route with
    ``openapi_extra=query_openapi(Model)``."""

    async def _parse(request: Request) -> M:  # async: a sync dependency costs a thread hop
        try:
            return model.model_validate(dict(request.query_params))
        except ValidationError as exc:
            raise RequestValidationError(
                [{**e, "loc": ("query", *e["loc"])} for e in exc.errors(include_url=False)]
            ) from None

    _parse.__name__ = f"query_{model.__name__}"
    return _parse


def query_openapi(model: type[QueryModel]) -> dict[str, Any]:
    """The OpenAPI ``parameters`` of ``model`` (one optional ``query`` parameter per field,
    described as FastAPI describes a ``Query()`` parameter), for a route's ``openapi_extra``."""
    schema = model.model_json_schema()
    if "$defs" in schema:
        raise ValueError(f"{model.__name__}: query fields must not need schema definitions")
    required = set(schema.get("required", ()))
    params: list[dict[str, Any]] = []
    for name, prop in schema["properties"].items():
        param: dict[str, Any] = {
            "name": name,
            "in": "query",
            "required": name in required,
            "schema": prop,
        }
        if "description" in prop:
            param["description"] = prop["description"]
        params.append(param)
    return {"parameters": params}
