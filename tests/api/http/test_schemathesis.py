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
from api.store import create_key
from api.store import TrialStore

MAX_EXAMPLES = 6


def _npy(frames) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, frames)
    return buffer.getvalue()


def _tiff(frames) -> bytes:
    buffer = io.BytesIO()
    tifffile.imwrite(buffer, frames, photometric="minisblack")
    return buffer.getvalue()


_FRAMES = np.arange(3 * 6 * 4, dtype=np.uint16).reshape(3, 6, 4)
# the uploads are raw binary: valid small stacks, wrong shapes, and random bytes
schemathesis.openapi.media_type("application/x-npy", st.one_of(
    st.sampled_from([_npy(_FRAMES), _npy(np.zeros((2, 2))), _npy(np.full((2, 3, 3), np.nan))]),
    st.binary(max_size=256)))
schemathesis.openapi.media_type("image/tiff", st.one_of(
    st.just(_tiff(_FRAMES)), st.binary(max_size=256)))
schemathesis.openapi.media_type("application/x-hdf5", st.binary(max_size=256))
schemathesis.openapi.media_type("application/x-phantom-cine", st.binary(max_size=256))
schemathesis.openapi.media_type("application/x-photron-mraw", st.binary(max_size=256))


def _operations(app):
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    return [result.ok() for result in schema.get_all_operations()]


def _exercise(operation, headers, mode, known: dict, statuses: dict) -> None:
    @given(case=operation.as_strategy(generation_mode=mode), use_known=st.sampled_from([True, True, False]))
    @settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    def run(case, use_known):
        # most cases address an existing trial/job, so the deeper code runs too
        if use_known and mode is GenerationMode.POSITIVE and case.path_parameters:
            for name, value in known.items():
                if name in case.path_parameters:
                    case.path_parameters[name] = value
        # positive_data_acceptance is left out: some rules (exactly one drop
        # height, a cylinder's length) are cross-field checks that JSON Schema
        # does not express, so schema-valid bodies may rightly get 422.
        response = case.call_and_validate(headers=headers,
                                          excluded_checks=[positive_data_acceptance])
        statuses.setdefault(operation.label, set()).add(response.status_code)

    try:
        run()
    except Unsatisfiable:
        # nothing to make invalid (an operation without parameters or body)
        assert mode is GenerationMode.NEGATIVE


@pytest.mark.slow  # a fuzz run over every operation
@pytest.mark.parametrize("authenticated", [False, True], ids=["anonymous", "write-key"])
def test_schema_holds_for_every_operation(tmp_path, authenticated):
    settings_ = Settings(data_dir=tmp_path / "data", job_executor="thread",
                         max_upload_bytes=256 * 1024)
    store = TrialStore(settings_.data_dir)
    headers = {}
    if authenticated:
        headers = {"Authorization": f"Bearer {create_key(store, 'write')[1]}"}
    known = _populate(store)
    app = create_app(settings_)
    # DELETE last: it removes the known trial the other operations use
    operations = sorted(_operations(app), key=lambda op: op.method.upper() == "DELETE")
    assert len(operations) >= 18
    statuses: dict[str, set[int]] = {}
    for operation in operations:
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            _exercise(operation, headers, mode, known, statuses)
    assert all(code < 500 for codes in statuses.values() for code in codes)
    # the known trial was reached, not only 404s
    assert 200 in statuses["GET /api/v1/trials/{trial_id}"]
    assert 200 in statuses["GET /api/v1/trials/{trial_id}/fits/{version}"]
    if authenticated:
        assert 409 in statuses["PUT /api/v1/trials/{trial_id}/recording"]


def _populate(store: TrialStore) -> dict:
    """A trial with a recording, a track and a fit, and a finished job."""
    import acquisition

    trial_id = store.create_trial({"projectile": {"slug": "steel_ball_2p54cm", "mass_g": 66.0},
                                   "medium": {"slug": "glass_beads"}, "free_fall_cm": 5.0,
                                   "camera": {"cm_per_px": 0.01}})
    store.put_recording(trial_id, acquisition.Recording(
        _FRAMES, np.arange(3) * 1e-3, np.arange(3), {"source": "test", "cm_per_px": 0.01}))
    n = 3
    store.add_track(trial_id, {"t_s": np.arange(n) * 1e-3, "z_cm": np.array([0.0, -0.1, np.nan]),
                               "v_cm_s": np.full(n, -100.0), "valid": np.array([1, 1, 0], bool)},
                    {"test": True})
    store.add_fit(trial_id, {"k": 1.0e5, "d1": None, "v0": 99.0, "f0": 0.0,
                             "stderr": {"k": 10.0, "d1": None}, "model": "friction"}, {})
    job_id = "00000000000000ee"
    with store.transaction() as conn:
        conn.execute("INSERT INTO jobs (job_id, kind, trial_id, status, progress, params, created,"
                     " result_url) VALUES (?, 'fit', ?, 'succeeded', 1, '{}', '2026-01-01', ?)",
                     (job_id, trial_id, f"/api/v1/trials/{trial_id}/fits/1"))
    return {"trial_id": trial_id, "job_id": job_id, "version": 1}


def test_openapi_documents_errors_upload_and_security():
    schema = create_app(Settings(data_dir="unused", max_upload_bytes=12345)).openapi()
    assert schema["components"]["securitySchemes"]["HTTPBearer"] == {
        "type": "http", "scheme": "bearer",
        "description": "API key from `impactlab keys create --scope read|write`."}
    upload = schema["paths"]["/api/v1/trials/{trial_id}/recording"]["put"]
    assert set(upload["requestBody"]["content"]) == {"application/x-hdf5", "image/tiff",
                                                     "application/x-npy",
                                                     "application/x-phantom-cine",
                                                     "application/x-photron-mraw"}
    assert "size limit" in upload["requestBody"]["description"]
    assert upload["requestBody"]["description"].endswith("This server's limit: 12345 bytes.")
    assert upload["requestBody"]["x-max-upload-bytes"] == 12345
    assert {"201", "401", "403", "404", "409", "413", "415", "422"} <= set(upload["responses"])
    tracks = schema["paths"]["/api/v1/trials/{trial_id}/tracks"]["post"]
    assert {"202", "404", "409", "422"} <= set(tracks["responses"])
    assert tracks["security"] == [{"HTTPBearer": []}]
    reads = schema["paths"]["/api/v1/trials"]["get"]
    assert reads["security"] == [{}, {"HTTPBearer": []}]
