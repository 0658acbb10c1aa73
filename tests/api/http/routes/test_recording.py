"""Recording upload (HDF5, TIFF, NPY), download, size limit, types, conflicts."""

from __future__ import annotations

import io

import numpy as np
import pytest
import tifffile

import acquisition
from tests.api.support import TRIAL_BODY, tiny_recording

NO_RATE = {**TRIAL_BODY, "camera": {"cm_per_px": 0.0035}}


def new_trial(client, auth, body=TRIAL_BODY) -> str:
    return client.post("/api/v1/trials", json=body, headers=auth).json()["trial_id"]


def hdf5_bytes(recording, tmp_path) -> bytes:
    path = tmp_path / "upload.h5"
    recording.save(path)
    return path.read_bytes()


def npy_bytes(frames) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, frames)
    return buffer.getvalue()


def put(client, trial_id, content, content_type, auth, **params):
    return client.put(f"/api/v1/trials/{trial_id}/recording", content=content,
                      headers={**auth, "Content-Type": content_type}, params=params)


def test_hdf5_upload_download_roundtrip(client, auth, tmp_path, store):
    trial_id = new_trial(client, auth)
    recording = tiny_recording()
    response = put(client, trial_id, hdf5_bytes(recording, tmp_path), "application/x-hdf5", auth)
    assert response.status_code == 201
    stored = store.trial_dir(trial_id) / "recording.h5"
    assert response.json() == {
        "n_frames": 6, "rows": 12, "cols": 5, "dtype": "uint16", "source": "test",
        "frame_rate_hz": 1000.0, "cm_per_px": 0.01, "stripe_pitch_cm": 0.03,
        "dropped_frames": 0, "size_bytes": stored.stat().st_size}
    assert client.get(f"/api/v1/trials/{trial_id}").json()["recording"] == response.json()
    download = client.get(f"/api/v1/trials/{trial_id}/recording")
    assert download.status_code == 200
    assert download.headers["content-type"] == "application/x-hdf5"
    assert download.content == stored.read_bytes()
    (tmp_path / "down.h5").write_bytes(download.content)
    again = acquisition.read_recording(tmp_path / "down.h5")
    np.testing.assert_array_equal(again.frames, recording.frames)
    np.testing.assert_array_equal(again.timestamps_s, recording.timestamps_s)
    assert again.meta["sample"]["projectile"] == "steel_ball_2p54cm"
    assert store.check() == []


def test_second_upload_is_409_and_keeps_the_first(client, auth, tmp_path, store):
    trial_id = new_trial(client, auth)
    first = tiny_recording(seed=1)
    assert put(client, trial_id, hdf5_bytes(first, tmp_path), "application/x-hdf5",
               auth).status_code == 201
    response = put(client, trial_id, npy_bytes(tiny_recording(seed=2).frames),
                   "application/x-npy", auth, frame_interval_s=0.001)
    assert response.status_code == 409
    assert response.json() == {
        "detail": f"trial '{trial_id}' already has a recording (raw data is immutable)"}
    np.testing.assert_array_equal(store.read_recording(trial_id).frames, first.frames)


@pytest.mark.parametrize("kind", ["application/x-npy", "image/tiff"])
def test_stack_upload_with_frame_interval(client, auth, store, kind):
    trial_id = new_trial(client, auth, NO_RATE)
    frames = tiny_recording(n_frames=4).frames
    if kind == "image/tiff":
        buffer = io.BytesIO()
        tifffile.imwrite(buffer, frames, photometric="minisblack")
        content = buffer.getvalue()
    else:
        content = npy_bytes(frames)
    response = put(client, trial_id, content, kind, auth, frame_interval_s=0.0005)
    assert response.status_code == 201
    body = response.json()
    assert body == {"n_frames": 4, "rows": 12, "cols": 5, "dtype": "uint16",
                    "source": f"upload:{kind}", "frame_rate_hz": 2000.0, "cm_per_px": 0.0035,
                    "stripe_pitch_cm": None, "dropped_frames": 0, "size_bytes": body["size_bytes"]}
    recording = store.read_recording(trial_id)
    np.testing.assert_array_equal(recording.frames, frames)
    np.testing.assert_allclose(recording.timestamps_s, [0, 0.0005, 0.001, 0.0015])


def test_frame_interval_missing_is_422(client, auth):
    trial_id = new_trial(client, auth, NO_RATE)
    response = put(client, trial_id, npy_bytes(tiny_recording().frames), "application/x-npy", auth)
    assert response.status_code == 422
    assert response.json() == {"detail": "query: `frame_interval_s` is required for TIFF and NPY "
                                         "uploads (or set camera.frame_rate_hz on the trial)"}


@pytest.mark.parametrize(("content", "detail"), [
    (npy_bytes(np.zeros((3, 4))), "body: `frames` must have shape (n, rows, cols), got (3, 4)"),
    (npy_bytes(np.zeros((1, 4, 4))), "body: `frames` needs n >= 2, rows >= 2, cols >= 1, "
                                     "got shape (1, 4, 4)"),
    (npy_bytes(np.full((2, 4, 4), np.nan)), "body: `frames` must be finite (no NaN or inf)"),
])
def test_wrong_frames_are_422(client, auth, content, detail):
    trial_id = new_trial(client, auth)
    response = put(client, trial_id, content, "application/x-npy", auth, frame_interval_s=0.001)
    assert response.status_code == 422
    assert response.json() == {"detail": detail}


def test_garbage_hdf5_is_422_and_leaves_nothing(client, auth, store):
    trial_id = new_trial(client, auth)
    response = put(client, trial_id, b"not an hdf5 file" * 10, "application/x-hdf5", auth)
    assert response.status_code == 422
    assert response.json()["detail"].startswith("body: not a readable impactlab HDF5 recording")
    assert list((store.data_dir / "uploads").iterdir()) == []
    assert store.check() == []


def test_unsupported_type_is_415(client, auth):
    trial_id = new_trial(client, auth)
    response = put(client, trial_id, b"frames", "text/plain", auth)
    assert response.status_code == 415
    assert response.json() == {"detail": "Content-Type must be one of application/x-hdf5, "
                                         "image/tiff, application/x-npy, "
                                         "application/x-phantom-cine, "
                                         "application/x-photron-mraw; got 'text/plain'"}


def test_oversize_stream_is_413_without_buffering(client, auth, store, settings):
    trial_id = new_trial(client, auth)
    sent = []

    def body():  # no Content-Length: the limit is counted while streaming
        for _ in range(64):
            sent.append(1)
            yield b"\0" * (128 * 1024)

    response = put(client, trial_id, body(), "application/x-npy", auth, frame_interval_s=0.001)
    assert response.status_code == 413
    assert response.json() == {
        "detail": f"the upload exceeds the limit of {settings.max_upload_bytes} bytes"}
    assert list((store.data_dir / "uploads").iterdir()) == []
    assert client.get(f"/api/v1/trials/{trial_id}").json()["recording"] is None


def test_declared_oversize_is_413_before_reading(client, auth, settings):
    trial_id = new_trial(client, auth)
    response = client.put(f"/api/v1/trials/{trial_id}/recording", content=b"x",
                          headers={**auth, "Content-Type": "application/x-npy",
                                   "Content-Length": str(settings.max_upload_bytes + 1)})
    assert response.status_code == 413


def test_upload_to_unknown_trial_is_404(client, auth):
    response = put(client, "0123456789abcdef", b"x", "application/x-npy", auth)
    assert response.status_code == 404
    assert response.json() == {"detail": "unknown trial '0123456789abcdef'"}
    assert client.get("/api/v1/trials/0123456789abcdef/recording").status_code == 404


def test_download_without_recording_is_404(client, auth):
    trial_id = new_trial(client, auth)
    response = client.get(f"/api/v1/trials/{trial_id}/recording")
    assert response.status_code == 404
    assert response.json() == {"detail": f"trial '{trial_id}' has no recording"}


def test_colour_tiff_is_422(client, auth):
    trial_id = new_trial(client, auth)
    buffer = io.BytesIO()
    tifffile.imwrite(buffer, np.zeros((8, 6, 3), np.uint8), photometric="rgb")
    response = put(client, trial_id, buffer.getvalue(), "image/tiff", auth, frame_interval_s=0.001)
    assert response.status_code == 422
    assert response.json() == {"detail": "body: colour TIFF (axes 'YXS'); frames must be "
                                         "single-channel pages"}


def test_a_recording_is_replaced_only_when_asked_and_the_old_one_is_kept(client, auth, store):
    """409 without ``replace``; with it the old file stays as recording-1.h5 and the results of
    the old recording are stale."""
    trial_id = client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]
    first, second = tiny_recording(seed=1), tiny_recording(seed=2)
    for recording, params, expected in ((first, {}, 201), (second, {}, 409),
                                        (second, {"replace": "true"}, 201)):
        body = io.BytesIO()
        np.save(body, recording.frames)
        response = client.put(f"/api/v1/trials/{trial_id}/recording", content=body.getvalue(),
                              params={"frame_interval_s": 1e-3, **params},
                              headers={**auth, "Content-Type": "application/x-npy"})
        assert response.status_code == expected, response.text
    np.testing.assert_array_equal(store.read_recording(trial_id).frames, second.frames)
    kept = store.trial_dir(trial_id) / "recording-1.h5"
    np.testing.assert_array_equal(acquisition.read_recording(kept).frames, first.frames)
