"""Property-based tests of the HTTP API over its own OpenAPI schema (schemathesis): no
request the schema allows, nor the malformed ones it derives from it, makes the server
fail (5xx). With the token; a few examples per operation."""

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error

from usvgnc.web.server import create_app

TOKEN = "schemathesis-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}

schema = schemathesis.openapi.from_asgi("/openapi.json", create_app(TOKEN))


def test_the_schema_lists_the_api_and_its_security():
    doc = schema.raw_schema
    assert {"/api/health", "/api/simulate", "/api/path/import", "/api/path/export",
            "/api/live/stop"} <= set(doc["paths"])
    assert doc["paths"]["/api/health"]["get"]["security"] == []
    assert doc["paths"]["/api/simulate"]["post"]["security"] == [{"bearer": []}, {"token": []}]
    assert doc["components"]["securitySchemes"]["bearer"] == {"type": "http",
                                                              "scheme": "bearer"}


@schema.parametrize()
@settings(max_examples=20, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                 HealthCheck.data_too_large])
def test_no_request_makes_the_server_fail(case):
    response = case.call(headers=AUTH)
    assert response.status_code < 500, (case.method, case.path, response.text[:300])
    case.validate_response(response, checks=[not_a_server_error])


@pytest.mark.parametrize("operation", ["GET /api/laws", "POST /api/simulate"])
def test_without_the_token_every_answer_is_401(operation):
    case = schema[operation.split()[1]][operation.split()[0]].Case()
    assert case.call().status_code == 401
