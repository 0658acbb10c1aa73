"""The pages one by one: the trials table, predictions, errors, offline docs, layout."""

from __future__ import annotations

import math

import pytest

import fitting

from .conftest import SAMPLES, WIDTHS, screenshots, serving, use_key

STEEL = "steel_ball_2p54cm"
PP = "hollow_pp_ball"
BEADS = "glass_beads"


def _create(client, projectile: str, free_fall_cm: float) -> str:
    body = {"projectile": projectile, "medium": BEADS, "free_fall_cm": free_fall_cm,
            "camera": {"cm_per_px": 0.0035}}
    response = client.post("/api/v1/trials", json=body)
    assert response.status_code == 201, response.text
    return response.json()["trial_id"]


def _rows(page) -> list[dict]:
    return page.eval_on_selector_all("#trials tbody tr[data-trial-id]", """rows => rows.map(r => ({
        id: r.dataset.trialId, projectile: r.querySelector('.c-projectile').title,
        height: Number(r.children[4].textContent)}))""")


def _wait_rows(page, n: int) -> None:
    page.wait_for_function(
        f"document.querySelectorAll('#trials tbody tr[data-trial-id]').length == {n}")


def test_trials_table_filters_sorts_and_pages(live_server, page, screenshot_dir):
    with live_server.api() as client:
        steel = [_create(client, STEEL, h) for h in (5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0,
                                                     40.0, 45.0, 50.0, 55.0)]
        pp = _create(client, PP, 7.5)
    page.goto(live_server.url + "/trials")
    _wait_rows(page, 12)
    assert page.inner_text("#page-info") == "1–12 of 12"
    assert [row["id"] for row in _rows(page)] == [pp, *reversed(steel)]  # newest first

    page.select_option("#f-projectile", PP)
    page.click("#filters button[type=submit]")
    _wait_rows(page, 1)
    assert _rows(page) == [{"id": pp, "projectile": PP, "height": 7.5}]
    assert "projectile=hollow_pp_ball" in page.url
    assert page.inner_text("#count") == "(1)"

    page.select_option("#f-projectile", STEEL)
    page.select_option("#f-limit", "10")
    page.click("#filters button[type=submit]")
    _wait_rows(page, 10)
    page.click("#trials th button[data-sort=free_fall_cm]")  # ascending drop height
    page.wait_for_function("document.querySelector('th[aria-sort=ascending] button')"
                           "?.dataset.sort == 'free_fall_cm'")
    _wait_rows(page, 10)
    assert [row["height"] for row in _rows(page)] == [5.0 * n for n in range(1, 11)]
    page.click("#next")
    page.wait_for_function("document.getElementById('page-info').textContent == '11–11 of 11'")
    assert [row["height"] for row in _rows(page)] == [55.0]
    assert page.is_disabled("#next") and not page.is_disabled("#prev")
    page.focus("#prev")  # the keyboard presses "Previous"
    page.keyboard.press("Enter")
    page.wait_for_function("document.getElementById('page-info').textContent == '1–10 of 11'")
    page.click("#trials th button[data-sort=free_fall_cm]")  # descending
    page.wait_for_function("document.querySelector('th[aria-sort=descending] button')"
                           "?.dataset.sort == 'free_fall_cm'")
    assert [row["height"] for row in _rows(page)][:3] == [55.0, 50.0, 45.0]

    # dates: none of them were made tomorrow
    page.fill("#f-from", "2999-01-01")
    page.click("#filters button[type=submit]")
    page.wait_for_function("document.getElementById('page-info').textContent == '0–0 of 0'")
    assert page.inner_text("#trials tbody") == "No trials match."

    page.goto(live_server.url + "/trials?projectile=hollow_pp_ball")  # a shared link
    _wait_rows(page, 1)
    assert page.input_value("#f-projectile") == PP
    screenshots(page, screenshot_dir, "trials-filtered")


def test_prediction_answers_fitting_final_depth(live_server, page, screenshot_dir):
    page.goto(live_server.url + "/predict")
    page.check("#mode-parameters")
    values = {"p-m": 70.514, "p-k": 61056.0, "p-d1": 8.0835, "p-v0": 198.0, "p-f0": 0.0}
    for field, value in values.items():
        page.fill(f"#{field}", repr(value))
    page.click("#p-submit")
    page.wait_for_selector("#answer[data-seq='1'][data-mode=parameters] #answer-depth")
    assert page.locator("#answer-empirical").count() == 0
    expected = fitting.final_depth(198.0, m=70.514, k=61056.0, d1=8.0835)
    shown = float(page.get_attribute("#answer-depth", "data-value"))
    assert shown == pytest.approx(float(expected), rel=1e-12)
    assert page.inner_text("#answer-depth") == f"{float(f'{float(expected):.6g}'):g} cm"
    assert page.locator("#plot-pvz canvas").count() == 1
    stop = float(page.get_attribute("#answer-stop", "data-value"))
    assert stop == pytest.approx(float(fitting.time_to_stop(198.0, m=70.514, k=61056.0,
                                                             d1=8.0835)), rel=1e-9)

    page.check("#mode-materials")
    page.select_option("#p-projectile", STEEL)
    page.select_option("#p-medium", BEADS)
    page.select_option("#p-height-kind", "free_fall_cm")
    page.fill("#p-height", "20")
    page.click("#p-submit")
    page.wait_for_selector("#answer[data-seq='2'][data-mode=materials]")
    k, d1 = fitting.predict_drag(fitting.PROJECTILES[STEEL], fitting.MEDIA[BEADS])
    mass = float(page.get_attribute("#answer-m", "data-value"))
    v0 = math.sqrt(2 * fitting.G_CM_S2 * 20.0)
    assert float(page.get_attribute("#answer-v0", "data-value")) == pytest.approx(v0, rel=1e-12)
    expected = fitting.final_depth(v0, m=mass, k=float(k), d1=float(d1))
    assert float(page.get_attribute("#answer-depth", "data-value")) == pytest.approx(
        float(expected), rel=1e-9)
    screenshots(page, screenshot_dir, "predict")

    page.fill("#p-height", "1e6")  # the API's 422 detail, readable
    page.click("#p-submit")
    message = page.locator("#messages .message.error").first
    message.wait_for()
    assert message.inner_text().startswith("Invalid (422): free_fall_cm: Input should be less "
                                           "than or equal to 100000")


def test_unknown_trial_shows_the_404_detail(live_server, page):
    page.goto(live_server.url + "/trials/0123456789abcdef")
    message = page.locator("#messages .message.error").first
    message.wait_for()
    assert message.inner_text().startswith("Not found (404): unknown trial '0123456789abcdef'")
    assert "Not found (404)" in page.inner_text("#meta")
    page.goto(live_server.url + "/trials/not-an-id")
    message = page.locator("#messages .message.error").first
    message.wait_for()
    assert message.inner_text().startswith("Invalid (422): trial_id: String should match pattern")


def test_read_key_cannot_write_and_says_why(live_server, page):
    from api.web._bridge import TrialStore, create_key

    read_key = create_key(TrialStore(live_server.data_dir), "read", "web tests")[1]
    page.goto(live_server.url + "/trials")
    use_key(page, read_key)
    page.click("#c-submit")
    message = page.locator("#messages .message.error").last
    message.wait_for()
    assert message.inner_text().startswith(
        "Forbidden (403): this API key has scope 'read'; writing needs scope 'write'")
    page.click("#key-forget")
    assert page.evaluate("sessionStorage.getItem('impactlab.apiKey')") is None
    assert page.inner_text("#key-status") == "no key: reading only"


def test_docs_work_offline(live_server, page):
    outside = []

    def only_local(route):
        if route.request.url.startswith(live_server.url):
            route.continue_()
        else:
            outside.append(route.request.url)
            route.abort()

    page.route("**/*", only_local)
    page.goto(live_server.url + "/docs")
    page.wait_for_selector(".swagger-ui .info .title")
    assert page.inner_text(".swagger-ui .info .title").startswith("impactlab")
    assert outside == []


@pytest.mark.parametrize("path", ["/trials", "/predict", "/campaign", "/trials/0123456789abcdef"])
def test_controls_are_labelled_and_fit_a_phone(live_server, page, path):
    page.set_viewport_size({"width": WIDTHS["phone"], "height": 800})
    page.goto(live_server.url + path)
    page.wait_for_load_state("networkidle")
    unlabelled = page.evaluate("""() => Array.from(document.querySelectorAll(
        'input:not([type=hidden]), select, textarea, button')).filter(el => !(
        (el.labels && el.labels.length) || el.getAttribute('aria-label') ||
        (el.tagName === 'BUTTON' && el.textContent.trim()))).map(el => el.id || el.outerHTML)""")
    assert unlabelled == []
    assert page.evaluate("document.documentElement.scrollWidth") <= WIDTHS["phone"]


def test_reads_with_a_key_when_the_server_requires_one(tmp_path, page):
    with serving(tmp_path / "data", require_key_for_reads=True) as server, server.api() as client:
        trial_id = _create(client, STEEL, 20.0)
        response = client.put(f"/api/v1/trials/{trial_id}/recording",
                              content=(SAMPLES / "steel_beads_h5.h5").read_bytes(),
                              headers={"Content-Type": "application/x-hdf5"})
        assert response.status_code == 201, response.text
        page.goto(server.url + "/trials")
        message = page.locator("#messages .message.error").first
        message.wait_for()
        assert message.inner_text().startswith("Refused (401): missing API key")
        use_key(page, server.write_key)
        page.reload()  # the key outlives a reload (session storage), the page now reads
        _wait_rows(page, 1)
        page.goto(f"{server.url}/trials/{trial_id}")
        page.wait_for_function("document.getElementById('frame-image').naturalWidth > 0")
        with page.expect_download() as download:
            page.click(f"#downloads a[href='/api/v1/trials/{trial_id}/recording']")
        assert download.value.suggested_filename == f"{trial_id}.h5"
        saved = tmp_path / "downloaded.h5"
        download.value.save_as(saved)
        assert saved.read_bytes() == client.get(f"/api/v1/trials/{trial_id}/recording").content
