# SPDX-License-Identifier: BSD-3-Clause
"""Seeded schemathesis run over the whole OpenAPI schema against a live server: no 5xx, no schema breaks."""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import content_type_conformance, response_schema_conformance

from service.kit.settings import Settings
from service.main import create_app

from ..conftest import LiveServer

pytestmark = pytest.mark.contract

# the schema comes from the app itself (no server needed to collect the tests)
schema = schemathesis.openapi.from_dict(create_app(Settings(environment="test")).openapi())


@pytest.fixture(scope="module")
def live_url(tmp_path_factory):
    from service.kit.migrations import upgrade

    url = "sqlite:///" + str(tmp_path_factory.mktemp("contract") / "contract.db")
    upgrade(url)
    srv = LiveServer(url, CRASHLPM_WORKERS="2", CRASHLPM_MAX_SAMPLES="20000").start()
    try:
        yield srv.url
    finally:
        srv.stop()


@schema.parametrize()
@settings(
    max_examples=25,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.function_scoped_fixture],
)
def test_no_server_errors_and_responses_match_the_schema(case, live_url):
    response = case.call(base_url=live_url, timeout=30)
    case.validate_response(response, checks=(not_a_server_error, response_schema_conformance, content_type_conformance))
