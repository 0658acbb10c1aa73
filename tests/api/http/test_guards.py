"""The request guards: trusted hosts, cross-origin writes, auth before the body,
JSON size limit, stalled bodies (api/http/_guards.py)."""

from __future__ import annotations

import asyncio
import json

import pytest

from api import Settings, create_app, get_settings
from api.http._guards import INVALID_HOST, HostRule
from tests.api.support import TRIAL_BODY, make_client


def asgi_call(app, method, path, headers, chunks, *, delay_s=0.0):
    """Call the ASGI app directly; return (status, body, how many chunks were received)."""
    sent = {"status": None, "body": b""}
    calls = {"n": 0}

    async def receive():
        if calls["n"] >= len(chunks):
            await asyncio.sleep(3600)
        calls["n"] += 1
        if delay_s:
            await asyncio.sleep(delay_s)
        return {"type": "http.request", "body": chunks[calls["n"] - 1],
                "more_body": calls["n"] < len(chunks)}

    async def send(message):
        if message["type"] == "http.response.start":
            sent["status"] = message["status"]
        elif message["type"] == "http.response.body":
            sent["body"] += message.get("body", b"")

    scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": method,
             "scheme": "http", "path": path, "raw_path": path.encode(), "query_string": b"",
             "root_path": "", "server": ("testserver", 80), "client": ("127.0.0.1", 5000),
             "headers": [(k.lower().encode(), v.encode()) for k, v in
                         {"host": "testserver", **headers}.items()]}

    async def main():
        async with app.router.lifespan_context(app):
            await app(scope, receive, send)

    asyncio.run(main())
    return sent["status"], json.loads(sent["body"] or b"null"), calls["n"]


@pytest.fixture
def app(settings):
    app = create_app()
    app.dependency_overrides[get_settings] = lambda: settings
    app.state.services.clear()
    return app


def test_anonymous_write_is_refused_before_the_body_is_read(app, write_key):
    big = b"[" + b"0," * 50_000 + b"0]"
    status, body, received = asgi_call(app, "POST", "/api/v1/trials",
                                       {"content-type": "application/json"}, [big] * 100)
    assert (status, body, received) == (
        401, {"detail": "missing API key (Authorization: Bearer <key>)"}, 0)
    status, body, received = asgi_call(
        app, "POST", "/api/v1/trials",
        {"content-type": "application/json", "authorization": "Bearer ilk_wrong"}, [big])
    assert (status, body, received) == (401, {"detail": "invalid API key"}, 0)


def test_json_body_over_the_limit_is_413(client, auth, settings):
    limit = settings.max_json_bytes
    assert limit == 1024**2
    body = json.dumps({**TRIAL_BODY, "notes": "x" * limit}).encode()
    response = client.post("/api/v1/trials", content=body,
                           headers={**auth, "Content-Type": "application/json"})
    assert response.status_code == 413
    assert response.json() == {"detail": "the JSON body exceeds this server's limit of 1048576 "
                                         "bytes (max_json_bytes)"}
    assert client.get("/api/v1/trials").json()["count"] == 0


def test_streamed_json_body_is_counted(app, auth):
    """No Content-Length: the bytes are counted as they arrive; reading stops past the limit."""
    chunk = b" " * (256 * 1024)
    status, body, received = asgi_call(app, "POST", "/api/v1/trials",
                                       {"content-type": "application/json", **auth},
                                       [chunk] * 40)
    assert status == 413 and received == 5
    assert body == {"detail": "the JSON body exceeds this server's limit of 1048576 bytes "
                              "(max_json_bytes)"}


def test_a_stalled_body_times_out(store_path, write_key):
    settings = Settings(data_dir=store_path, job_executor="thread", body_timeout_s=0.05)
    app = create_app(settings)
    status, body, _ = asgi_call(app, "POST", "/api/v1/trials",
                                {"content-type": "application/json",
                                 "authorization": f"Bearer {write_key}"},
                                [b"{", b"}"], delay_s=0.5)
    assert (status, body) == (408, {"detail": "the request body stalled: no data for 0.05 s "
                                              "(body_timeout_s)"})


def test_unknown_host_is_refused(client):
    response = client.get("/api/v1/health", headers={"Host": "rebind.evil.example"})
    assert response.status_code == 400
    assert response.headers["content-type"] == "application/json"
    assert response.json() == {"detail": INVALID_HOST}
    for bad in ("", "evil.example:80", "127.0.0.1.evil.example", "[::1", "a b", "[::zz]:80"):
        refused = client.get("/api/v1/health", headers={"Host": bad})
        assert (refused.status_code, refused.json()) == (400, {"detail": INVALID_HOST}), bad
    assert client.get("/api/v1/health", headers={"Host": "localhost:8000"}).status_code == 200
    assert client.get("/api/v1/health", headers={"Host": "[::1]:8000"}).status_code == 200
    assert client.get("/api/v1/health", headers={"Host": "127.0.0.1"}).status_code == 200


def test_trusted_hosts_are_a_setting(store_path):
    settings = Settings(data_dir=store_path, job_executor="thread",
                        trusted_hosts=("lab.example.org",))
    with make_client(settings) as client:
        assert client.get("/api/v1/health").status_code == 400
        assert client.get("/api/v1/health",
                          headers={"Host": "lab.example.org"}).status_code == 200
    assert Settings.from_env({"IMPACTLAB_TRUSTED_HOSTS": "a.example, b.example"}).trusted_hosts \
        == ("a.example", "b.example")


def test_host_rule_follows_starlettes_patterns():
    rule = HostRule(["lab.example.org", "*.campus.example", "::1"])
    assert [rule.allows(h) for h in ("lab.example.org", "LAB.example.org:8000", "a.campus.example",
                                     "b.a.campus.example:1", "[::1]:8000", "[::1]")] == [True] * 6
    assert [rule.allows(h) for h in ("campus.example", "evil.example", "lab.example.org.evil",
                                     "::1", None, "lab.example.org:99999999")] == [False] * 6
    assert HostRule(["*"]).allows("anything.example")
    with pytest.raises(ValueError, match="trusted_hosts"):
        HostRule(["evil*.example"])


@pytest.fixture
def open_client(store_path):
    settings = Settings(data_dir=store_path, job_executor="thread", open_mode=True)
    with make_client(settings) as client:
        yield client


def test_open_mode_refuses_an_invalid_key(open_client, write_key):
    response = open_client.post("/api/v1/trials", json=TRIAL_BODY,
                                headers={"Authorization": "Bearer ilk_not-a-key"})
    assert response.status_code == 401
    assert response.json() == {"detail": "invalid API key"}
    assert response.headers["www-authenticate"] == "Bearer"
    assert open_client.post("/api/v1/trials", json=TRIAL_BODY).status_code == 201
    valid = open_client.post("/api/v1/trials", json=TRIAL_BODY,
                             headers={"Authorization": f"Bearer {write_key}"})
    assert valid.status_code == 201


@pytest.mark.parametrize(("content_type", "content"), [
    ("text/plain", json.dumps(TRIAL_BODY)),
    ("application/x-www-form-urlencoded", "projectile=steel_ball_2p54cm"),
    ("multipart/form-data; boundary=x", "--x--"),
    ("application/json", json.dumps(TRIAL_BODY)),
])
def test_cross_origin_writes_are_refused_in_open_mode(open_client, content_type, content):
    response = open_client.post("/api/v1/trials", content=content,
                                headers={"Content-Type": content_type,
                                         "Origin": "http://evil.example"})
    assert response.status_code == 403
    assert response.json() == {"detail": "cross-origin write refused: Origin "
                                         "'http://evil.example' is not this server "
                                         "('testserver')"}
    assert open_client.get("/api/v1/trials").json()["count"] == 0


def test_cross_origin_job_submission_is_refused(open_client, tmp_path):
    trial_id = open_client.post("/api/v1/trials", json=TRIAL_BODY).json()["trial_id"]
    for origin in ("http://evil.example", "null", "http://testserver.evil.example",
                   "http://testserver:8001"):
        response = open_client.post(f"/api/v1/trials/{trial_id}/tracks", content="x",
                                    headers={"Content-Type": "text/plain", "Origin": origin})
        assert response.status_code == 403, origin
    response = open_client.delete(f"/api/v1/trials/{trial_id}",
                                  headers={"Sec-Fetch-Site": "cross-site"})
    assert response.status_code == 403
    assert response.json() == {"detail": "a write from another site (Sec-Fetch-Site) is refused"}
    assert open_client.get("/api/v1/jobs").json()["data"] == []


def test_same_origin_writes_pass(open_client):
    for origin in ("http://testserver", "http://TESTSERVER:80"):
        response = open_client.post("/api/v1/trials", json=TRIAL_BODY,
                                    headers={"Origin": origin})
        assert response.status_code == 201, origin


def test_cross_origin_reads_and_anonymous_predictions_still_answer(client):
    response = client.get("/api/v1/materials", headers={"Origin": "http://elsewhere.example"})
    assert response.status_code == 200
    response = client.post("/api/v1/predictions/parameters",
                           json={"mass_g": 67.0, "k_g_s2": 4.0e4, "d1_cm": 4.0, "v0_cm_s": 200.0})
    assert response.status_code == 200, response.text


def test_deeply_nested_json_body_is_422(client, auth):
    body = '{"notes": ' + "[" * 100_000 + "]" * 100_000 + "}"
    response = client.post("/api/v1/trials", content=body,
                           headers={**auth, "Content-Type": "application/json"})
    assert response.status_code == 422
    assert client.get("/api/v1/trials").status_code == 200


def test_openapi_documents_the_json_limit(client):
    operation = client.get("/openapi.json").json()["paths"]["/api/v1/trials"]["post"]
    assert operation["requestBody"]["x-max-json-bytes"] == 1024**2
    assert operation["responses"]["413"]["description"] == (
        "JSON body over this server's limit of 1048576 bytes (max_json_bytes).")
