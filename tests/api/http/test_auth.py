"""API keys: hashed storage, scopes, 401/403, open mode, the keys command."""

from __future__ import annotations

import hashlib
import logging

import pytest

from api import Settings
from api.store import authenticate, create_key, list_keys, revoke_key
from api.cli import main
from tests.api.support import TRIAL_BODY, make_client

NO_KEY = {"detail": "writes are refused: no API key is configured; create one with "
                    "`impactlab keys create --scope write` or start with --open"}


def test_keys_are_stored_hashed(store):
    key_id, token = create_key(store, "write", "alice")
    with store.connect() as conn:
        row = dict(conn.execute("SELECT * FROM api_keys").fetchone())
    assert row["key_hash"] == hashlib.sha256(token.encode()).hexdigest()
    assert token not in str(row)
    assert authenticate(store, token).scope == "write"
    assert authenticate(store, token + "x") is None
    assert list_keys(store) == [{"key_id": key_id, "scope": "write", "label": "alice",
                                 "created": row["created"]}]
    revoke_key(store, key_id)
    assert authenticate(store, token) is None


def test_bad_scope_is_rejected(store):
    with pytest.raises(ValueError, match="`scope` must be one of"):
        create_key(store, "admin")


def test_writes_refused_without_any_key_configured(client):
    response = client.post("/api/v1/trials", json=TRIAL_BODY)
    assert response.status_code == 401
    assert response.json() == NO_KEY
    assert response.headers["www-authenticate"] == "Bearer"


def test_missing_wrong_and_read_only_keys(client, write_key, read_key):
    response = client.post("/api/v1/trials", json=TRIAL_BODY)
    assert response.status_code == 401
    assert response.json() == {"detail": "missing API key (Authorization: Bearer <key>)"}
    response = client.post("/api/v1/trials", json=TRIAL_BODY,
                           headers={"Authorization": "Bearer ilk_wrong"})
    assert response.status_code == 401
    assert response.json() == {"detail": "invalid API key"}
    response = client.post("/api/v1/trials", json=TRIAL_BODY,
                           headers={"Authorization": f"Bearer {read_key}"})
    assert response.status_code == 403
    assert response.json() == {"detail": "this API key has scope 'read'; "
                                         "writing needs scope 'write'"}
    response = client.post("/api/v1/trials", json=TRIAL_BODY,
                           headers={"Authorization": f"Bearer {write_key}"})
    assert response.status_code == 201


def test_reads_open_but_a_wrong_key_is_401(client, read_key):
    assert client.get("/api/v1/trials").status_code == 200
    assert client.get("/api/v1/trials", headers={"Authorization": f"Bearer {read_key}"}
                      ).status_code == 200
    response = client.get("/api/v1/trials", headers={"Authorization": "Bearer nope"})
    assert response.status_code == 401
    assert response.json() == {"detail": "invalid API key"}


def test_reads_can_require_a_key(settings, read_key):
    with make_client(settings.model_copy(update={"require_key_for_reads": True})) as client:
        response = client.get("/api/v1/trials")
        assert response.status_code == 401
        assert response.json() == {"detail": "missing API key (Authorization: Bearer <key>)"}
        ok = client.get("/api/v1/trials", headers={"Authorization": f"Bearer {read_key}"})
        assert ok.status_code == 200


def test_open_mode_accepts_writes_and_says_so(settings, caplog):
    with caplog.at_level(logging.WARNING, logger="impactlab.api"):
        with make_client(settings.model_copy(update={"open_mode": True})) as client:
            response = client.post("/api/v1/trials", json=TRIAL_BODY)
    assert response.status_code == 201
    assert any("OPEN MODE" in record.getMessage() for record in caplog.records)


def test_keys_command_prints_the_key_once(store_path, capsys):
    assert main(["keys", "--data-dir", str(store_path), "create", "--scope", "read",
                 "--label", "bob"]) == 0
    captured = capsys.readouterr()
    token = captured.out.strip()
    assert token.startswith("ilk_") and "not shown again" in captured.err
    from api import TrialStore

    store = TrialStore(store_path)
    principal = authenticate(store, token)
    assert principal.scope == "read"
    assert main(["keys", "--data-dir", str(store_path), "list"]) == 0
    listed = capsys.readouterr().out
    assert principal.key_id in listed and "bob" in listed and token not in listed
    assert main(["keys", "--data-dir", str(store_path), "revoke", principal.key_id]) == 0
    assert main(["keys", "--data-dir", str(store_path), "revoke", principal.key_id]) == 1
    assert "unknown key" in capsys.readouterr().err


def test_settings_from_env(tmp_path):
    settings = Settings.from_env({"IMPACTLAB_DATA_DIR": str(tmp_path),
                                  "IMPACTLAB_OPEN_MODE": "true",
                                  "IMPACTLAB_MAX_UPLOAD_BYTES": "1000"})
    assert (settings.data_dir, settings.open_mode, settings.max_upload_bytes) == (
        tmp_path, True, 1000)
    with pytest.raises(ValueError, match="max_upload_bytes"):
        Settings.from_env({"IMPACTLAB_MAX_UPLOAD_BYTES": "-1"})


def test_keys_data_dir_after_the_action(store_path, tmp_path, capsys):
    assert main(["keys", "create", "--scope", "write", "--data-dir", str(store_path)]) == 0
    token = capsys.readouterr().out.strip()
    from api import TrialStore

    assert authenticate(TrialStore(store_path), token).scope == "write"
    # a --data-dir before the action is kept, not reset by the action's default
    assert main(["keys", "--data-dir", str(store_path), "list"]) == 0
    assert token not in (listed := capsys.readouterr().out) and "write" in listed
    other = tmp_path / "other-store"
    assert main(["keys", "list", "--data-dir", str(other)]) == 0
    assert capsys.readouterr().out == ""
