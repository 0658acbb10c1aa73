"""Uploads under attack: HDF5 that points outside itself, files declaring huge arrays,
metadata that is not what it claims; acquisitions over the memory budget.

Every attack file is built here. The rule checked: nothing outside the
uploaded bytes is ever read, nothing over ``max_decoded_bytes`` is allocated,
and each refusal is a 422 whose detail says why (and names no server path).
"""

from __future__ import annotations

import io
import json

import h5py
import numpy as np
import pytest
import tifffile

from api import Settings
from tests.api.support import TRIAL_BODY, make_client, tiny_recording

CAMERA = "entry/instrument/camera"
SECRET = b"root:x:0:0:secret-outside-the-store\n" * 8  # 296 bytes


def new_trial(client, auth) -> str:
    return client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]


def put(client, trial_id, content, auth, content_type="application/x-hdf5", **params):
    return client.put(f"/api/v1/trials/{trial_id}/recording", content=content,
                      headers={**auth, "Content-Type": content_type}, params=params)


def write_layout(path, *, data=None, userblock_size=0, **data_options):
    """A minimal impactlab HDF5 layout; ``data`` (or ``data_options``) makes camera/data."""
    with h5py.File(path, "w", userblock_size=userblock_size) as h5:
        camera = h5.create_group(CAMERA)
        h5["entry"].create_group("sample")
        if data is not None:
            camera.create_dataset("data", data=data)
        elif data_options:
            camera.create_dataset("data", **data_options)
        camera.create_dataset("timestamps", data=np.arange(4) * 1e-3)
        camera.create_dataset("frame_id", data=np.arange(4))
        camera.attrs["meta_json"] = json.dumps({"source": "test", "cm_per_px": 0.01})
    return path


@pytest.fixture
def secret(tmp_path):
    """A file outside the data directory that no upload may reach."""
    path = tmp_path / "outside" / "secret.txt"
    path.parent.mkdir()
    path.write_bytes(SECRET)
    return path


def assert_refused(client, trial_id, response, *words):
    assert response.status_code == 422, response.text
    detail = response.json()["detail"]
    for word in words:
        assert word in detail, detail
    assert "/" + "tmp" not in detail and str(client.app) not in detail
    assert client.get(f"/api/v1/trials/{trial_id}").json()["recording"] is None


def test_external_raw_storage_is_refused(client, auth, tmp_path, secret, store):
    path = write_layout(tmp_path / "external.h5", shape=(4, 8, 8), dtype="u1",
                        external=[(str(secret), 0, h5py.h5f.UNLIMITED)])
    trial_id = new_trial(client, auth)
    response = put(client, trial_id, path.read_bytes(), auth)
    assert_refused(client, trial_id, response, "external raw storage",
                   "'entry/instrument/camera/data'")
    assert response.json()["detail"] == (
        "body: dataset 'entry/instrument/camera/data' has external raw storage (its data "
        "lives in other files); an uploaded recording must be self-contained")
    assert str(secret) not in response.text
    assert store.check() == []


def test_external_link_is_refused(client, auth, tmp_path, secret):
    target = tmp_path / "outside" / "real.h5"
    tiny_recording(n_frames=4).save(target)
    path = tmp_path / "link.h5"
    with h5py.File(path, "w") as h5:
        h5.create_group("entry/instrument")
        h5.create_group("entry/sample")
        h5["entry/instrument/camera"] = h5py.ExternalLink(str(target), "/" + CAMERA)
    trial_id = new_trial(client, auth)
    response = put(client, trial_id, path.read_bytes(), auth)
    assert_refused(client, trial_id, response, "external link")
    assert response.json()["detail"] == (
        "body: 'entry/instrument/camera' is an external link (to another file); an uploaded "
        "recording must be self-contained")


def test_virtual_dataset_is_refused(client, auth, tmp_path, secret):
    target = tmp_path / "outside" / "source.h5"
    with h5py.File(target, "w") as h5:
        h5.create_dataset("frames", data=np.arange(256, dtype=np.uint8).reshape(4, 8, 8))
    path = write_layout(tmp_path / "virtual.h5")
    layout = h5py.VirtualLayout(shape=(4, 8, 8), dtype="u1")
    layout[:] = h5py.VirtualSource(str(target), "frames", shape=(4, 8, 8))
    with h5py.File(path, "a") as h5:
        h5[CAMERA].create_virtual_dataset("data", layout)
    trial_id = new_trial(client, auth)
    response = put(client, trial_id, path.read_bytes(), auth)
    assert_refused(client, trial_id, response, "is virtual")


def test_soft_link_is_refused(client, auth, tmp_path):
    path = write_layout(tmp_path / "soft.h5", data=np.zeros((4, 8, 8), np.uint8))
    with h5py.File(path, "a") as h5:
        h5["entry/truth"] = h5py.SoftLink("/" + CAMERA)
    trial_id = new_trial(client, auth)
    response = put(client, trial_id, path.read_bytes(), auth)
    assert_refused(client, trial_id, response, "soft link", "'entry/truth'")


def test_user_block_is_refused(client, auth, tmp_path):
    path = write_layout(tmp_path / "userblock.h5", data=np.zeros((4, 8, 8), np.uint8),
                        userblock_size=512)
    with open(path, "r+b") as handle:  # what a polyglot file hides there
        handle.write(b"#!/bin/sh\necho hidden\n")
    trial_id = new_trial(client, auth)
    response = put(client, trial_id, path.read_bytes(), auth)
    assert_refused(client, trial_id, response, "user block (512 bytes)")


def test_clean_upload_is_rewritten_by_the_server(client, auth, tmp_path, store):
    """The stored copy is the server's own file: chunked, compressed, with the trial id."""
    path = write_layout(tmp_path / "plain.h5",
                        data=np.arange(4 * 8 * 8, dtype=np.uint16).reshape(4, 8, 8))
    trial_id = new_trial(client, auth)
    response = put(client, trial_id, path.read_bytes(), auth)
    assert response.status_code == 201, response.text
    stored = store.trial_dir(trial_id) / "recording.h5"
    assert stored.read_bytes() != path.read_bytes()
    with h5py.File(stored, "r") as h5:
        assert h5.userblock_size == 0
        assert h5["entry"].attrs["trial_id"] == trial_id
        data = h5[CAMERA + "/data"]
        assert data.chunks == (1, 8, 8) and data.compression == "gzip"
        np.testing.assert_array_equal(data[()], np.arange(256, dtype=np.uint16).reshape(4, 8, 8))


# -- the memory budget ----------------------------------------------------------
@pytest.fixture
def tight(store_path):
    """A server whose memory budget is 1 MiB."""
    settings = Settings(data_dir=store_path, job_executor="thread", job_workers=1,
                        max_upload_bytes=4 * 1024**2, max_decoded_bytes=1024**2)
    with make_client(settings) as test_client:
        yield test_client


@pytest.fixture
def bomb_client(store_path):
    settings = Settings(data_dir=store_path, job_executor="thread", job_workers=1,
                        max_upload_bytes=4 * 1024**2, max_decoded_bytes=64 * 1024**2)
    with make_client(settings) as test_client:
        yield test_client


def test_tiny_hdf5_declaring_a_huge_array_is_refused(bomb_client, auth, tmp_path):
    """8 KB declaring 10 x 10000 x 10000 (the issue's attack): refused before decoding."""
    path = write_layout(tmp_path / "bomb.h5", shape=(10, 10000, 10000), dtype="u1",
                        chunks=(1, 100, 100), compression="gzip")
    assert path.stat().st_size < 20000
    trial_id = new_trial(bomb_client, auth)
    response = put(bomb_client, trial_id, path.read_bytes(), auth)
    assert_refused(bomb_client, trial_id, response)
    # frames 1e9 bytes, timestamps and frame ids 4 x 8 bytes each
    assert response.json() == {"detail": (
        "body: the HDF5 recording would take 1000000064 bytes (0.931 GiB) in memory, over this "
        "server's memory budget max_decoded_bytes = 67108864 bytes (0.0625 GiB; "
        "IMPACTLAB_MAX_DECODED_BYTES)")}


def test_declared_sizes_count_against_the_budget(tight, auth, tmp_path):
    """HDF5, NPY and TIFF: the declared shape x item size decides, before decoding."""
    trial_id = new_trial(tight, auth)
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<u2", "fortran_order": False, "shape": (20000, 4096, 4096)})
    response = put(tight, trial_id, header.getvalue(), auth, "application/x-npy",
                   frame_interval_s=1e-3)
    assert_refused(tight, trial_id, response, "the .npy array would take 671088640000 bytes",
                   "max_decoded_bytes = 1048576 bytes")
    tiff = io.BytesIO()
    tifffile.imwrite(tiff, np.zeros((3, 512, 512), np.uint16), photometric="minisblack")  # 1.5 MiB decoded
    response = put(tight, trial_id, tiff.getvalue(), auth, "image/tiff", frame_interval_s=1e-3)
    assert_refused(tight, trial_id, response, "the TIFF stack would take 1572864 bytes")
    path = write_layout(tmp_path / "big.h5", shape=(4, 1024, 1024), dtype="<f4",
                        chunks=(1, 64, 64), compression="gzip")
    response = put(tight, trial_id, path.read_bytes(), auth)
    assert_refused(tight, trial_id, response, "the HDF5 recording would take 16777280 bytes")


def test_within_budget_uploads_are_accepted(tight, auth):
    trial_id = new_trial(tight, auth)
    tiff = io.BytesIO()
    frames = np.arange(3 * 64 * 32, dtype=np.uint16).reshape(3, 64, 32)
    tifffile.imwrite(tiff, frames, photometric="minisblack")
    response = put(tight, trial_id, tiff.getvalue(), auth, "image/tiff", frame_interval_s=1e-3)
    assert response.status_code == 201, response.text
    assert response.json()["n_frames"] == 3


def test_truncated_npy_is_refused(client, auth):
    trial_id = new_trial(client, auth)
    buffer = io.BytesIO()
    np.save(buffer, np.zeros((4, 8, 8), np.uint16))
    response = put(client, trial_id, buffer.getvalue()[:-100], auth, "application/x-npy",
                   frame_interval_s=1e-3)
    assert_refused(client, trial_id, response, "not a readable .npy array")


def test_acquisition_over_the_memory_budget_is_refused(client, auth):
    trial_id = new_trial(client, auth)
    response = client.post(f"/api/v1/trials/{trial_id}/acquisitions", headers=auth,
                           json={"n_frames": 20000, "rows": 4096, "cols": 4096})
    assert response.status_code == 422
    assert response.json() == {"detail": (
        "body: an acquisition of n_frames x rows x cols = 20000 x 4096 x 4096 (8 bytes per "
        "pixel while rendering) would take 2684354560000 bytes (2.5e+03 GiB) in memory, over "
        "this server's memory budget max_decoded_bytes = 4294967296 bytes (4 GiB; "
        "IMPACTLAB_MAX_DECODED_BYTES)")}
    assert client.get("/api/v1/jobs").json()["data"] == []


# -- metadata --------------------------------------------------------------------
def upload_with_meta(client, auth, tmp_path, meta_json: str):
    path = write_layout(tmp_path / "meta.h5", data=np.zeros((4, 8, 8), np.uint16))
    with h5py.File(path, "a") as h5:
        h5[CAMERA].attrs["meta_json"] = meta_json
    trial_id = new_trial(client, auth)
    return trial_id, put(client, trial_id, path.read_bytes(), auth)


def test_metadata_that_is_not_a_number_is_refused(client, auth, tmp_path):
    trial_id, response = upload_with_meta(client, auth, tmp_path,
                                          json.dumps({"source": "x", "cm_per_px": "abc"}))
    assert_refused(client, trial_id, response)
    assert response.json() == {"detail": "body: metadata `cm_per_px` must be a number, got 'abc'"}
    assert client.get("/api/v1/trials").status_code == 200


@pytest.mark.parametrize(("meta", "detail"), [
    ({"frame_rate_hz": -5.0}, "body: metadata `frame_rate_hz` must be > 0.0 and <= 100000000.0, "
                              "got -5.0"),
    ({"dropped_frames": 1.5}, "body: metadata `dropped_frames` must be an integer from 0 to "
                              "1000000000, got 1.5"),
    ({"bit_depth": True}, "body: metadata `bit_depth` must be an integer from 1 to 64, got True"),
])
def test_metadata_out_of_range_is_refused(client, auth, tmp_path, meta, detail):
    trial_id, response = upload_with_meta(client, auth, tmp_path, json.dumps(meta))
    assert_refused(client, trial_id, response)
    assert response.json() == {"detail": detail}


@pytest.mark.parametrize("depth", [40, 100_000])
def test_deeply_nested_metadata_is_refused(client, auth, tmp_path, depth):
    trial_id, response = upload_with_meta(client, auth, tmp_path,
                                          '{"x": ' + "[" * depth + "]" * depth + "}")
    assert_refused(client, trial_id, response, "nested")
    assert client.get("/api/v1/trials").status_code == 200
