"""High-speed camera files uploaded into a trial: Phantom .cine, Photron .mraw + .cih (tar)."""

from __future__ import annotations

import hashlib
import io
import json
import tarfile

import h5py
import numpy as np
import pyMRAW
import pytest

import acquisition
from api.pipeline import _camera_upload
from tests.acquisition.cine_writer import pack_12bit, write_cine
from tests.api.support import TRIAL_BODY

CINE = "application/x-phantom-cine"
MRAW = "application/x-photron-mraw"
TRIGGER = (1_700_000_123 << 32) | 0x9ABCDEF1
MRAW_INFO = {"Record Rate(fps)": 20000, "Shutter Speed(s)": "1/50000", "Start Frame": -4,
             "Camera Type": "FASTCAM SA-Z type 2100K-M-64GB", "Trigger Mode": "Start",
             "Date": "2026/12/15", "Time": "01:02:03"}


def new_trial(client, auth) -> str:
    return client.post("/api/v1/trials", json=TRIAL_BODY, headers=auth).json()["trial_id"]


def put(client, trial_id, content, content_type, auth, **params):
    headers = {**auth} if content_type is None else {**auth, "Content-Type": content_type}
    return client.put(f"/api/v1/trials/{trial_id}/recording", content=content, headers=headers,
                      params=params)


def cine_bytes(tmp_path, frames, bits=None, **options) -> bytes:
    path = tmp_path / "drop.cine"
    write_cine(path, frames, bits=bits, trigger_time=TRIGGER, real_bpp=bits, **options)
    return path.read_bytes()


def mraw_files(tmp_path, frames, bits) -> tuple[bytes, bytes]:
    """(cih, mraw) bytes written by pyMRAW's writer (12-bit: its .cih, packed data)."""
    if bits == 12:
        mraw, cih = pyMRAW.save_mraw(frames.astype(np.uint16), str(tmp_path / "drop.cih"),
                                     bit_depth=16, info_dict={**MRAW_INFO, "Color Bit": 12,
                                                              "EffectiveBit Depth": 12})
        with open(mraw, "wb") as handle:
            handle.write(pack_12bit(frames.ravel()))
    else:
        mraw, cih = pyMRAW.save_mraw(frames, str(tmp_path / "drop.cih"), bit_depth=bits,
                                     info_dict=MRAW_INFO)
    with open(cih, "rb") as header, open(mraw, "rb") as data:
        return header.read(), data.read()


def tar_bytes(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w", format=tarfile.USTAR_FORMAT) as archive:
        for name, data in members.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            archive.addfile(info, io.BytesIO(data))
    return buffer.getvalue()


def stored_camera_attrs(store, trial_id) -> dict:
    with h5py.File(store.trial_dir(trial_id) / "recording.h5", "r") as handle:
        camera = handle["entry/instrument/camera"]
        return {key: (value.decode() if isinstance(value, bytes) else value)
                for key, value in camera.attrs.items()}


def assert_nothing_left(store, trial_id):
    assert store.read_trial(trial_id)["recording"] is None
    assert not (store.trial_dir(trial_id) / "recording.h5").exists()
    uploads = store.data_dir / "uploads"
    assert not uploads.exists() or list(uploads.iterdir()) == []
    assert store.check() == []


@pytest.mark.parametrize("bits", [8, 10, 12, 16])
def test_cine_upload_stores_frames_bit_exact_and_the_camera(client, auth, store, tmp_path,
                                                            rng, bits):
    trial_id = new_trial(client, auth)
    high = 1 << bits
    frames = rng.integers(0, high, size=(9, 24, 10)).astype(np.uint8 if bits == 8 else np.uint16)
    body = cine_bytes(tmp_path, frames, bits=bits, serial=4242, camera_version=2512)
    expected = acquisition.read_cine(tmp_path / "drop.cine")
    response = put(client, trial_id, body, CINE, auth, filename="C:\\lab\\drop 7.cine")
    assert response.status_code == 201, response.text
    stored_file = store.trial_dir(trial_id) / "recording.h5"
    assert response.json() == {
        "n_frames": 9, "rows": 24, "cols": 10, "dtype": str(frames.dtype),
        "source": "upload:cine:drop 7.cine", "frame_rate_hz": 10000.0, "cm_per_px": 0.0035,
        "stripe_pitch_cm": 0.03, "dropped_frames": 0,
        "size_bytes": stored_file.stat().st_size}
    stored = store.read_recording(trial_id)
    np.testing.assert_array_equal(np.asarray(stored.frames), frames)
    assert stored.frames.dtype == frames.dtype
    np.testing.assert_array_equal(stored.timestamps_s, expected.timestamps_s)  # exact
    np.testing.assert_array_equal(stored.frame_ids, np.arange(9) - 3)
    camera = stored.meta["camera"]
    assert camera["source_file"] == "drop 7.cine"
    assert camera["sha256"] == hashlib.sha256(body).hexdigest()
    assert (camera["model"], camera["serial"], camera["bit_depth"]) == ("Phantom v2512", "4242",
                                                                        bits)
    assert stored.meta["sample"]["projectile"] == "steel_ball_2p54cm"
    attrs = stored_camera_attrs(store, trial_id)
    assert attrs["camera_model"] == "Phantom v2512"
    assert attrs["serial_number"] == "4242"
    assert attrs["source_file"] == "drop 7.cine"
    assert attrs["source_sha256"] == hashlib.sha256(body).hexdigest()
    assert attrs["trigger_time"] == expected.meta["camera"]["trigger_time"]
    assert attrs["camera_frame_rate_hz"] == 10000.0
    assert attrs["camera_exposure_s"] == pytest.approx(expected.meta["exposure_s"], rel=1e-12)
    assert attrs["camera_bit_depth"] == bits
    assert list((store.data_dir / "uploads").iterdir()) == []


def test_cine_by_format_parameter(client, auth, store, tmp_path, rng):
    trial_id = new_trial(client, auth)
    frames = rng.integers(0, 256, size=(4, 8, 6)).astype(np.uint8)
    response = put(client, trial_id, cine_bytes(tmp_path, frames), "application/octet-stream",
                   auth, format="cine")
    assert response.status_code == 201, response.text
    assert response.json()["source"] == "upload:cine:upload.cine"
    np.testing.assert_array_equal(np.asarray(store.read_recording(trial_id).frames), frames)


def test_format_contradicting_the_content_type_is_415(client, auth, store, tmp_path, rng):
    trial_id = new_trial(client, auth)
    frames = rng.integers(0, 256, size=(4, 8, 6)).astype(np.uint8)
    response = put(client, trial_id, cine_bytes(tmp_path, frames), "image/tiff", auth,
                   format="cine")
    assert (response.status_code, response.json()) == (415, {
        "detail": "Content-Type 'image/tiff' contradicts format=cine; send "
                  "application/x-phantom-cine, application/octet-stream or none"})
    assert_nothing_left(store, trial_id)


@pytest.mark.parametrize("cut, words", [
    (30, "truncated: 30 bytes, shorter than the 44-byte cine file header"),
    (500, "truncated: the setup block"),
    (-5, "truncated: image 8 of 9 ends at byte"),
])
def test_truncated_cine_is_422_naming_what_is_missing(client, auth, store, tmp_path, rng, cut,
                                                      words):
    trial_id = new_trial(client, auth)
    frames = rng.integers(0, 1 << 16, size=(9, 24, 10)).astype(np.uint16)
    body = cine_bytes(tmp_path, frames)
    response = put(client, trial_id, body[:cut], CINE, auth, filename="drop.cine")
    assert response.status_code == 422
    detail = response.json()["detail"]
    assert detail.startswith("body: not a readable Phantom .cine file: 'drop.cine': ")
    assert words in detail
    assert str(store.data_dir) not in detail and "/tmp" not in detail
    assert_nothing_left(store, trial_id)


def test_not_a_cine_is_422(client, auth, store):
    trial_id = new_trial(client, auth)
    response = put(client, trial_id, b"HDF\x00" * 100, CINE, auth)
    assert (response.status_code, response.json()) == (422, {
        "detail": "body: not a readable Phantom .cine file: 'upload.cine': not a Phantom cine "
                  "file: starts with b'HD', expected b'CI'"})
    assert_nothing_left(store, trial_id)


def test_cine_over_the_memory_budget_is_422(store_path, tmp_path, rng):
    from api import Settings
    from api.store import create_key
    from tests.api.support import make_client

    settings = Settings(data_dir=store_path, job_executor="thread", job_workers=1,
                        max_upload_bytes=4 * 1024 * 1024, max_decoded_bytes=1000)
    frames = rng.integers(0, 1 << 12, size=(9, 24, 10)).astype(np.uint16)
    body = cine_bytes(tmp_path, frames, bits=12)  # 3240 bytes packed, 4320 decoded
    with make_client(settings) as client:
        from api import TrialStore
        store = TrialStore(store_path)
        auth = {"Authorization": f"Bearer {create_key(store, 'write', 'tests')[1]}"}
        trial_id = new_trial(client, auth)
        response = put(client, trial_id, body, CINE, auth, filename="big.cine")
        assert response.status_code == 422
        assert response.json()["detail"].startswith(
            "body: the camera file 'big.cine' would take 4320 bytes")
        assert "max_decoded_bytes = 1000 bytes" in response.json()["detail"]
        assert_nothing_left(store, trial_id)


def test_failed_upload_leaves_a_stored_recording_untouched(client, auth, store, tmp_path, rng):
    trial_id = new_trial(client, auth)
    frames = rng.integers(0, 256, size=(5, 8, 6)).astype(np.uint8)
    body = cine_bytes(tmp_path, frames)
    assert put(client, trial_id, body, CINE, auth).status_code == 201
    stored_file = store.trial_dir(trial_id) / "recording.h5"
    before = (stored_file.read_bytes(), store.read_trial(trial_id))
    for attempt in (body[:200], body):  # a truncated file, then a good one: both refused
        response = put(client, trial_id, attempt, CINE, auth)
        assert response.status_code == 409
    assert (stored_file.read_bytes(), store.read_trial(trial_id)) == before
    assert sorted(p.name for p in store.trial_dir(trial_id).iterdir()) == ["recording.h5"]
    assert list((store.data_dir / "uploads").iterdir()) == []


@pytest.mark.parametrize("bits", [8, 12, 16])
@pytest.mark.parametrize("content_type, params", [(MRAW, {}),
                                                  ("application/x-tar", {"format": "mraw"})])
def test_mraw_tar_upload_stores_frames_bit_exact_and_the_camera(client, auth, store, tmp_path,
                                                                rng, bits, content_type, params):
    trial_id = new_trial(client, auth)
    high = 4096 if bits == 12 else 1 << bits
    frames = rng.integers(0, high, size=(9, 20, 12)).astype(np.uint8 if bits == 8 else np.uint16)
    cih, mraw = mraw_files(tmp_path, frames, bits)
    body = tar_bytes({"run3/drop.mraw": mraw, "run3/drop.cih": cih})  # data first: any order
    response = put(client, trial_id, body, content_type, auth, **params)
    assert response.status_code == 201, response.text
    assert response.json()["source"] == "upload:mraw:drop.mraw"
    assert response.json()["frame_rate_hz"] == 20000.0
    stored = store.read_recording(trial_id)
    np.testing.assert_array_equal(np.asarray(stored.frames), frames)
    np.testing.assert_array_equal(stored.frame_ids, np.arange(9) - 4)
    np.testing.assert_allclose(stored.timestamps_s, (np.arange(9) - 4) / 20000.0, rtol=1e-15)
    camera = stored.meta["camera"]
    assert (camera["source_file"], camera["header_file"]) == ("drop.mraw", "drop.cih")
    assert camera["sha256"] == hashlib.sha256(mraw).hexdigest()
    assert camera["header_sha256"] == hashlib.sha256(cih).hexdigest()
    attrs = stored_camera_attrs(store, trial_id)
    assert attrs["camera_model"] == "FASTCAM SA-Z type 2100K-M-64GB"
    assert attrs["trigger_time"] == "2026/12/15 01:02:03"
    assert attrs["camera_exposure_s"] == pytest.approx(2e-5, rel=1e-12)
    direct = acquisition.read_mraw(tmp_path / "drop.cih")  # the files pyMRAW wrote
    assert attrs["camera_bit_depth"] == direct.meta["camera"]["bit_depth"]
    assert attrs["storage_bits"] == bits
    assert attrs["source_sha256"] == hashlib.sha256(mraw).hexdigest()
    assert list((store.data_dir / "uploads").iterdir()) == []


@pytest.mark.parametrize("members, words", [
    ({"drop.mraw": b"\0" * 64}, "must hold exactly one .cih (or .cihx) and one .mraw, holds "
                                "['drop.mraw']"),
    ({"a.cih": b"x", "b.cih": b"y"}, "must hold exactly one .cih (or .cihx) and one .mraw"),
    ({"a.cih": b"x", "a.mraw": b"y", "notes.txt": b"z"}, "and more"),
])
def test_bad_mraw_tars_are_422(client, auth, store, members, words):
    trial_id = new_trial(client, auth)
    response = put(client, trial_id, tar_bytes(members), MRAW, auth)
    assert response.status_code == 422
    assert response.json()["detail"].startswith("body: the Photron tar ")
    assert words in response.json()["detail"]
    assert_nothing_left(store, trial_id)


def test_mraw_tar_with_a_link_is_422(client, auth, store, tmp_path):
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w") as archive:
        info = tarfile.TarInfo("drop.cih")
        info.type, info.linkname = tarfile.SYMTYPE, "/etc/passwd"
        archive.addfile(info)
        data = tarfile.TarInfo("drop.mraw")
        data.size = 4
        archive.addfile(data, io.BytesIO(b"\0\0\0\0"))
    trial_id = new_trial(client, auth)
    response = put(client, trial_id, buffer.getvalue(), MRAW, auth)
    assert (response.status_code, response.json()) == (422, {
        "detail": "body: the Photron tar members must be regular files (no links, directories "
                  "or devices)"})
    assert_nothing_left(store, trial_id)


def test_not_a_tar_and_compressed_tar_are_422(client, auth, store, tmp_path, rng):
    trial_id = new_trial(client, auth)
    frames = rng.integers(0, 256, size=(3, 8, 6)).astype(np.uint8)
    cih, mraw = mraw_files(tmp_path, frames, 8)
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz") as archive:
        for name, data in (("d.cih", cih), ("d.mraw", mraw)):
            info = tarfile.TarInfo(name)
            info.size = len(data)
            archive.addfile(info, io.BytesIO(data))
    for body in (b"just some bytes" * 50, buffer.getvalue()):
        response = put(client, trial_id, body, MRAW, auth)
        assert response.status_code == 422
        assert response.json()["detail"].startswith(
            "body: a Photron upload must be an uncompressed tar")
    assert_nothing_left(store, trial_id)


def test_truncated_mraw_data_is_422(client, auth, store, tmp_path, rng):
    trial_id = new_trial(client, auth)
    frames = rng.integers(0, 1 << 16, size=(6, 20, 12)).astype(np.uint16)
    cih, mraw = mraw_files(tmp_path, frames, 16)
    response = put(client, trial_id, tar_bytes({"drop.cih": cih, "drop.mraw": mraw[:-100]}),
                   MRAW, auth)
    assert (response.status_code, response.json()) == (422, {
        "detail": f"body: not a readable Photron .mraw/.cih pair: 'drop.mraw': truncated: "
                  f"{len(mraw) - 100} bytes, but 6 frames of 20 x 12 at 16 bits need "
                  f"{len(mraw)}"})
    assert_nothing_left(store, trial_id)


def test_truncated_tar_is_422(client, auth, store, tmp_path, rng):
    trial_id = new_trial(client, auth)
    frames = rng.integers(0, 256, size=(6, 20, 12)).astype(np.uint8)
    cih, mraw = mraw_files(tmp_path, frames, 8)
    body = tar_bytes({"drop.cih": cih, "drop.mraw": mraw})
    response = put(client, trial_id, body[:1024 + 512 + 700], MRAW, auth)
    assert response.status_code == 422
    assert response.json()["detail"].startswith("body: the Photron tar ")
    assert "truncated" in response.json()["detail"]
    assert_nothing_left(store, trial_id)


def test_mraw_without_pymraw_is_415_naming_the_extra(client, auth, store, tmp_path, rng,
                                                     monkeypatch):
    trial_id = new_trial(client, auth)
    frames = rng.integers(0, 256, size=(3, 8, 6)).astype(np.uint8)
    cih, mraw = mraw_files(tmp_path, frames, 8)

    def missing(*args, **kwargs):
        raise ModuleNotFoundError("reading Photron .mraw/.cih files needs pyMRAW")

    monkeypatch.setattr(_camera_upload.acquisition, "read_camera_file", missing)
    response = put(client, trial_id, tar_bytes({"d.cih": cih, "d.mraw": mraw}), MRAW, auth)
    assert (response.status_code, response.json()) == (415, {
        "detail": 'Photron .mraw uploads need pyMRAW on the server (pip install ".[mraw]"); '
                  "this server does not have it"})
    assert_nothing_left(store, trial_id)


def test_openapi_documents_the_camera_types(client):
    operation = client.get("/openapi.json").json()["paths"][
        "/api/v1/trials/{trial_id}/recording"]["put"]
    content = operation["requestBody"]["content"]
    assert {CINE, MRAW} <= set(content)
    assert "tar -cf drop.tar drop.cih drop.mraw" in operation["requestBody"]["description"]
    params = {p["name"]: p for p in operation["parameters"]}
    assert params["format"]["schema"]["anyOf"][0]["enum"] == ["hdf5", "tiff", "npy", "cine",
                                                              "mraw"]
    assert "filename" in params
    assert json.dumps(operation).count("pyMRAW") >= 1


def _wait_job(client, job_id: str, timeout_s: float = 120.0) -> dict:
    import time

    deadline = time.monotonic() + timeout_s  # a bound on waiting, not a timing assertion
    while True:
        job = client.get(f"/api/v1/jobs/{job_id}").json()
        if job["status"] in ("succeeded", "failed", "cancelled") or time.monotonic() > deadline:
            return job
        time.sleep(0.05)


def test_acquisition_from_an_emulated_pylon_camera(client, auth, store, monkeypatch):
    monkeypatch.setenv("PYLON_CAMEMU", "1")  # pylon's own camera emulator
    trial_id = new_trial(client, auth)
    response = client.post(f"/api/v1/trials/{trial_id}/acquisitions", headers=auth,
                           json={"source": "pylon", "n_frames": 8, "frame_rate_hz": 100.0})
    assert response.status_code == 202, response.text
    job = _wait_job(client, response.json()["job_id"])
    assert job["status"] == "succeeded", job["error"]
    recording = store.read_recording(trial_id)
    assert recording.frames.shape[0] == 8
    assert recording.meta["source"] == "pylon:0815-0000"
    assert recording.meta["camera"]["model"] == "Emulation"
    assert recording.meta["frame_rate_hz"] == pytest.approx(100.0)
    assert recording.meta["cm_per_px"] == 0.0035  # the trial's calibration
    assert recording.meta["sample"]["projectile"] == "steel_ball_2p54cm"


@pytest.mark.parametrize("source", ["pylon:../../etc", "pylon:", "basler"])
def test_bad_pylon_sources_are_422(client, auth, source):
    trial_id = new_trial(client, auth)
    response = client.post(f"/api/v1/trials/{trial_id}/acquisitions", headers=auth,
                           json={"source": source, "n_frames": 8})
    assert response.status_code == 422


@pytest.mark.parametrize("source", ["opencv:0", "auto"])
def test_acquisition_budget_is_the_opened_cameras_frame_size(store_path, tmp_path, monkeypatch,
                                                             source):
    """A camera with 1024 x 1024 16-bit frames: 100 frames are 210 MB, over a 64 MiB budget
    (the 512 x 48 the budget assumed before would have let them through: 19.7 MB). "auto" is
    opened as the job will open it: a real camera it finds (this camera file in its place)
    is budgeted at its own frames, not the synthetic camera's."""
    from api import Settings, TrialStore
    from api.store import create_key
    from tests.api.support import make_client

    frames = np.zeros((2, 1024, 1024), np.uint16)
    camera_file = tmp_path / "big-camera.h5"
    acquisition.Recording(frames, np.array([0.0, 1e-4]), np.arange(2),
                          {"source": "test camera", "frame_rate_hz": 1e4}).save(camera_file)
    real_open = acquisition.open_camera
    monkeypatch.setattr(acquisition, "open_camera", lambda asked, **options: real_open(
        f"file:{camera_file}" if asked == source else asked, **options))
    settings = Settings(data_dir=store_path, job_executor="thread", job_workers=1,
                        max_decoded_bytes=64 * 1024**2)
    with make_client(settings) as client:
        auth = {"Authorization": f"Bearer {create_key(TrialStore(store_path), 'write', 't')[1]}"}
        trial_id = new_trial(client, auth)
        response = client.post(f"/api/v1/trials/{trial_id}/acquisitions", headers=auth,
                               json={"source": source, "n_frames": 100})
        assert response.status_code == 422
        assert response.json() == {"detail": (
            f"body: an acquisition of n_frames x rows x cols = 100 x 1024 x 1024 from {source!r} "
            "(its frame size; 2 bytes per pixel) would take 209715200 bytes (0.195 GiB) in "
            "memory, over this server's memory budget max_decoded_bytes = 67108864 bytes "
            "(0.0625 GiB; IMPACTLAB_MAX_DECODED_BYTES)")}
        assert client.get(f"/api/v1/jobs?trial_id={trial_id}").json()["data"] == []
        # within the budget the same camera is accepted (and its frames streamed to disk)
        response = client.post(f"/api/v1/trials/{trial_id}/acquisitions", headers=auth,
                               json={"source": source, "n_frames": 2})
        assert response.status_code == 202
