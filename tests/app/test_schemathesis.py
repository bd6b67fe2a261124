"""Schemathesis over the committed ``openapi.yaml`` against the service, with a member key (issue
19): a bounded, reproducible run (hypothesis derandomized, a few positive and negative examples
per operation) asserting no 5xx, no status code the contract does not list for the operation and
no response that breaks its documented schema or content type.

The member key's studio holds a dataset, so that generated requests also reach past the 404s.
A key revoking itself is refused (409), so the run keeps its key to the end; the test checks it.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import requests
import schemathesis
from hypothesis import HealthCheck, Phase, given, settings
from schemathesis.checks import not_a_server_error
from schemathesis.core.result import Ok
from schemathesis.generation import GenerationMode
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)
from service_env import ServiceEnv, service_env

ROOT = Path(__file__).resolve().parents[2]
# tus chunks are raw bytes, sent as application/octet-stream would be
schemathesis.serializer.alias("application/offset+octet-stream", "application/octet-stream")
#: Examples per operation and generation mode (positive: valid per the contract; negative:
#: invalid): 4 x 2 x 44 operations take some 20 s per backend; 12 (680 cases) took 42-51 s,
#: also without failure.
EXAMPLES = 4
CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance,
          response_schema_conformance]
#: Operations left out: the event stream stays open until its job ends (the flow tests read
#: it).
SKIP = {("GET", "/v1/jobs/{job_id}/events")}


@pytest.fixture(scope="module", params=["postgres", "sqlite"])
def senv(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
         ) -> Iterator[ServiceEnv]:
    """Both backends: PostgreSQL refuses text SQLite stores (NUL), so 500s differ."""
    with service_env(request.param, tmp_path_factory.mktemp(f"st-{request.param}")) as env:
        yield env


@pytest.fixture(scope="module")
def generated() -> list[tuple[Any, GenerationMode, list[Any], list[str]]]:
    """Every operation's generated cases, per generation mode, with any generation failure.

    Made once for both backends: the run is derandomized and its test body never raises, so
    hypothesis draws the same cases whatever the service answers (drawing is most of the
    run's time: 7,600 draws, most refused by the schema's filters, for 352 cases; 18 of 28
    s on the SQLite backend at load 3)."""
    schema = schemathesis.openapi.from_path(ROOT / "openapi.yaml")
    out = []
    for result in schema.get_all_operations():
        assert isinstance(result, Ok), result  # the committed contract is a valid schema
        op = result.ok()
        if (op.method.upper(), op.path) in SKIP:
            continue
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            out.append((op, mode, *_generate(op, mode)))
    return out


def test_schemathesis_finds_no_5xx_nor_contract_breaks(
        senv: ServiceEnv, generated: list[tuple[Any, GenerationMode, list[Any], list[str]]]
) -> None:
    key = senv.new_studio("fuzzed")
    headers = {"Authorization": f"Bearer {key}"}
    with senv.client(key) as c:
        assert c.post("/v1/datasets", json={"name": "fuzz"}).status_code == 201
        me = c.get("/v1/me").json()
    operations = {(op.method.upper(), op.path) for op, *_ in generated}
    failures: list[str] = []
    cases = 0
    start = time.monotonic()
    session = requests.Session()
    for op, mode, examples, not_generated in generated:
        failures += not_generated
        ran, failed = _fuzz(op, mode, examples, senv.url, headers, session)
        cases += ran
        failures += failed
    elapsed = time.monotonic() - start
    print(f"schemathesis: {len(operations)} operations, {cases} cases, {len(failures)} "
          f"failures, {elapsed:.1f} s")
    assert cases >= len(operations) * 2, cases
    assert not failures, "\n".join(failures)
    with senv.client(key) as c:  # the member key survived the run
        assert c.get("/v1/me").json() == me


def _generate(op: Any, mode: GenerationMode) -> tuple[list[Any], list[str]]:
    """EXAMPLES generated cases of one operation, and the failure if generation failed."""
    where = f"{op.method.upper()} {op.path} ({mode.value})"
    seen: list[Any] = []
    failures: list[str] = []

    @settings(max_examples=EXAMPLES, derandomize=True, database=None, deadline=None,
              phases=[Phase.generate], suppress_health_check=list(HealthCheck))
    @given(case=op.as_strategy(generation_mode=mode))
    def run(case: Any) -> None:
        seen.append(case)

    try:
        run()
    except Exception as exc:  # generation could not satisfy the schema
        if "Unsatisfiable" not in type(exc).__name__:
            failures.append(f"{where}: {type(exc).__name__}: {str(exc)[:300]}")
    return seen, failures


def _fuzz(op: Any, mode: GenerationMode, examples: list[Any], url: str,
          headers: dict[str, str], session: requests.Session) -> tuple[int, list[str]]:
    """Send one operation's generated cases; the number sent and every failure."""
    where = f"{op.method.upper()} {op.path} ({mode.value})"
    failures: list[str] = []
    for case in examples:
        try:
            response = case.call(base_url=url, headers=headers, session=session, timeout=30)
        except Exception as exc:  # the request itself failed (hypothesis reported it so)
            failures.append(f"{where}: {type(exc).__name__}: {str(exc)[:300]}")
            continue
        try:
            case.validate_response(response, checks=CHECKS)
        except (Exception, BaseExceptionGroup) as exc:  # reported together by the test
            failures.append(f"{where}: {response.status_code} {type(exc).__name__}: "
                            f"{str(exc)[:600]}\n    {case.as_curl_command()[:600]}")
    return len(examples), failures
