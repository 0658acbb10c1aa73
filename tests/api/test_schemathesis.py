"""Schemathesis over the whole OpenAPI schema, in-process (ASGI), with and without a key.

Bounded: a few examples per operation and generation mode. Asserts no 5xx and
that every answer conforms to the documented schema (status code, content
type, headers, body).
"""

from __future__ import annotations

import io

import numpy as np
import pytest
import tifffile
from hypothesis import strategies as st
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode
from schemathesis.specs.openapi.checks import positive_data_acceptance

from api import Settings, create_app
from api._auth import create_key
from api._store import TrialStore

MAX_EXAMPLES = 6


def _npy(frames) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, frames)
    return buffer.getvalue()


def _tiff(frames) -> bytes:
    buffer = io.BytesIO()
    tifffile.imwrite(buffer, frames)
    return buffer.getvalue()


_FRAMES = np.arange(3 * 6 * 4, dtype=np.uint16).reshape(3, 6, 4)
# the uploads are raw binary: valid small stacks, wrong shapes, and random bytes
schemathesis.openapi.media_type("application/x-npy", st.one_of(
    st.sampled_from([_npy(_FRAMES), _npy(np.zeros((2, 2))), _npy(np.full((2, 3, 3), np.nan))]),
    st.binary(max_size=256)))
schemathesis.openapi.media_type("image/tiff", st.one_of(
    st.just(_tiff(_FRAMES)), st.binary(max_size=256)))
schemathesis.openapi.media_type("application/x-hdf5", st.binary(max_size=256))


def _operations(app):
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    return [result.ok() for result in schema.get_all_operations()]


def _exercise(operation, headers, mode) -> None:
    @given(case=operation.as_strategy(generation_mode=mode))
    @settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    def run(case):
        # positive_data_acceptance is left out: some rules (exactly one drop
        # height, a cylinder's length) are cross-field checks that JSON Schema
        # does not express, so schema-valid bodies may rightly get 422.
        case.call_and_validate(headers=headers, excluded_checks=[positive_data_acceptance])

    try:
        run()
    except Unsatisfiable:
        # nothing to make invalid (an operation without parameters or body)
        assert mode is GenerationMode.NEGATIVE


@pytest.mark.parametrize("authenticated", [False, True], ids=["anonymous", "write-key"])
def test_schema_holds_for_every_operation(tmp_path, authenticated):
    settings_ = Settings(data_dir=tmp_path / "data", job_executor="thread",
                         max_upload_bytes=256 * 1024)
    store = TrialStore(settings_.data_dir)
    headers = {}
    if authenticated:
        headers = {"Authorization": f"Bearer {create_key(store, 'write')[1]}"}
    app = create_app(settings_)
    operations = _operations(app)
    assert len(operations) >= 18
    for operation in operations:
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            _exercise(operation, headers, mode)


def test_openapi_documents_errors_upload_and_security():
    schema = create_app(Settings(data_dir="unused")).openapi()
    assert schema["components"]["securitySchemes"]["HTTPBearer"] == {
        "type": "http", "scheme": "bearer",
        "description": "API key from `impactlab keys create --scope read|write`."}
    upload = schema["paths"]["/api/v1/trials/{trial_id}/recording"]["put"]
    assert set(upload["requestBody"]["content"]) == {"application/x-hdf5", "image/tiff",
                                                     "application/x-npy"}
    assert "size limit" in upload["requestBody"]["description"]
    assert {"201", "401", "403", "404", "409", "413", "415", "422"} <= set(upload["responses"])
    tracks = schema["paths"]["/api/v1/trials/{trial_id}/tracks"]["post"]
    assert {"202", "404", "409", "422"} <= set(tracks["responses"])
    assert tracks["security"] == [{"HTTPBearer": []}]
    reads = schema["paths"]["/api/v1/trials"]["get"]
    assert reads["security"] == [{}, {"HTTPBearer": []}]
