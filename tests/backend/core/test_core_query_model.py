"""backend.core.query: one-call query models keep FastAPI's Query() contract (values, 422s,
OpenAPI)."""

from __future__ import annotations

from typing import Annotated, Literal

import pytest
from fastapi import Depends, FastAPI, Query
from fastapi.testclient import TestClient
from pydantic import Field

from backend.core.errors import install_error_handlers
from backend.core.pagination import DEFAULT_LIMIT, Limit, Offset, sort_field
from backend.core.query import QueryModel, parse_query, query_openapi

Sort = sort_field(["name", "created_at"], default="name")


class Things(QueryModel):
    q: Annotated[str | None, Field(max_length=5, description="Search")] = None
    side: Literal["left", "right"] | None = None
    archived: Annotated[bool, Field(description="Also archived")] = False
    limit: Limit = DEFAULT_LIMIT
    offset: Offset = 0
    sort: Sort = "name"


def _app() -> FastAPI:
    app = FastAPI()
    install_error_handlers(app)

    @app.get("/model", openapi_extra=query_openapi(Things))
    async def by_model(query: Annotated[Things, Depends(parse_query(Things))]) -> dict[str, object]:
        return query.model_dump()

    @app.get("/plain")
    async def plain(
        q: Annotated[str | None, Query(max_length=5, description="Search")] = None,
        side: Literal["left", "right"] | None = None,
        archived: Annotated[bool, Query(description="Also archived")] = False,
        limit: Annotated[int, Query(ge=1, le=200, description="Page size (max 200)")] = 50,
        offset: Annotated[int, Query(ge=0, le=10_000_000, description="Items to skip")] = 0,
        sort: Annotated[
            str,
            Query(
                pattern="^-?(name|created_at)$",
                description="Sort field, '-' prefix for descending; one of: name, created_at",
            ),
        ] = "name",
    ) -> dict[str, object]:
        return {"q": q, "side": side, "archived": archived, "limit": limit, "offset": offset,
                "sort": sort}  # fmt: skip

    return app


@pytest.fixture(scope="module")
def client() -> TestClient:
    return TestClient(_app())


@pytest.mark.parametrize(
    "params",
    [
        {},
        {"q": "ab", "side": "left", "archived": "true", "limit": "7", "offset": "3"},
        {"sort": "-created_at", "archived": "0", "unknown": "ignored"},
        [("limit", "3"), ("limit", "9")],  # given twice: the last value, as FastAPI
    ],
)
def test_values_are_fastapis(client: TestClient, params: object) -> None:
    a = client.get("/model", params=params)  # type: ignore[arg-type]
    b = client.get("/plain", params=params)  # type: ignore[arg-type]
    assert a.status_code == b.status_code == 200
    assert a.json() == b.json()


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"q": "toolong"}, "query.q"),
        ({"side": "up"}, "query.side"),
        ({"archived": "maybe"}, "query.archived"),
        ({"limit": "0"}, "query.limit"),
        ({"limit": "x"}, "query.limit"),
        ({"offset": "-1"}, "query.offset"),
        ({"sort": "secret"}, "query.sort"),
    ],
)
def test_invalid_is_a_422_naming_the_field(
    client: TestClient, params: dict[str, str], field: str
) -> None:
    a = client.get("/model", params=params)
    b = client.get("/plain", params=params)
    assert a.status_code == b.status_code == 422
    assert a.headers["content-type"].startswith("application/problem+json")
    assert [e["loc"] for e in a.json()["errors"]] == [field]
    assert [e["loc"] for e in b.json()["errors"]] == [field]


def test_openapi_documents_the_same_parameters(client: TestClient) -> None:
    paths = client.app.openapi()["paths"]  # type: ignore[attr-defined]
    by_model = paths["/model"]["get"]["parameters"]
    plain = paths["/plain"]["get"]["parameters"]
    assert by_model == plain


def test_a_field_needing_definitions_is_refused() -> None:
    from enum import Enum

    class Colour(Enum):
        RED = "red"

    class Bad(QueryModel):
        colour: Colour | None = None

    with pytest.raises(ValueError, match="definitions"):
        query_openapi(Bad)
