"""Schemathesis over the API's OpenAPI document, against the ASGI app on the
synthetic season: for every operation, generated paths and queries, valid and
invalid, each response checked by schemathesis's checks (no 5xx, status codes
and bodies as documented, content types, invalid input rejected). Bounded: a
few examples per operation and mode, derandomised (the same run each time)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import pytest

schemathesis = pytest.importorskip("schemathesis")

EXAMPLES = 15


@pytest.fixture(scope="module")
def web_schema(season: SimpleNamespace) -> Any:
    from logger.agronomy.web.app import ServeOptions, create_app

    app = create_app(ServeOptions(db=season.db, recordings=season.folder))
    return schemathesis.openapi.from_asgi("/api/v1/openapi.json", app)


#: operations whose parameters depend on each other in ways an OpenAPI document cannot say (one set or the
#: other; a field or passes): a schema-valid request can still be refused with a 400 and a message
CROSS_PARAMETER = {"/api/v1/compare/difference", "/api/v1/exports/{kind}"}


def _run(schema: Any, mode: Any) -> tuple[list[str], int]:
    from hypothesis import HealthCheck, given, settings
    from schemathesis.specs.openapi.checks import positive_data_acceptance

    failures: list[str] = []
    operations = 0
    for result in schema.get_all_operations():
        op = result.ok()
        if mode == "negative" and not list(op.iter_parameters()):
            continue  # nothing to make invalid
        operations += 1

        @given(case=op.as_strategy(generation_mode=mode))
        @settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True,
                  database=None)  # fmt: skip
        def check(case: Any) -> None:
            excluded = [positive_data_acceptance] if case.operation.path in CROSS_PARAMETER else []
            case.call_and_validate(excluded_checks=excluded)

        try:
            check()
        except Exception as exc:  # every operation is run; the failures are reported together
            failures.append(f"{op.method.upper()} {op.path} ({mode}): {exc}")
    return failures, operations


def test_every_operation_answers_valid_requests_as_documented_and_never_with_a_5xx(web_schema: Any) -> None:
    from schemathesis import GenerationMode

    failures, n = _run(web_schema, GenerationMode.POSITIVE)
    assert n >= 14
    assert not failures, "\n\n".join(failures)


def test_every_operation_refuses_invalid_requests_with_a_4xx(web_schema: Any) -> None:
    from schemathesis import GenerationMode

    failures, n = _run(web_schema, GenerationMode.NEGATIVE)
    assert n >= 11
    assert not failures, "\n\n".join(failures)
