"""The whole workflow in a real browser: create, upload, process, fit, look, campaign."""

from __future__ import annotations

import re

import pytest

from .conftest import SAMPLES, WIDTHS, screenshots, use_key

STEEL = "steel_ball_2p54cm"
BEADS = "glass_beads"
SAMPLE = SAMPLES / "steel_beads_h20.h5"


def _number(text: str) -> float:
    return float(text.split("±")[0].strip())


pytestmark = pytest.mark.slow  # end to end in a real browser


def test_write_without_key_is_refused_and_shown(live_server, page):
    page.goto(live_server.url + "/trials")
    page.select_option("#c-projectile", STEEL)
    page.click("#c-submit")
    message = page.locator("#messages .message.error").first
    message.wait_for()
    assert message.inner_text().startswith(
        "Refused (401): missing API key (Authorization: Bearer <key>)")
    with live_server.api() as client:
        assert client.get("/api/v1/trials").json()["count"] == 0


def test_create_upload_process_fit_and_campaign(live_server, page, screenshot_dir):
    page.goto(live_server.url + "/trials")
    use_key(page, live_server.write_key)
    assert page.input_value("#api-key") == ""  # the key is not left in the page
    assert live_server.write_key not in page.content()
    assert page.context.cookies() == []
    page.select_option("#c-projectile", STEEL)
    page.select_option("#c-medium", BEADS)
    page.fill("#c-free-fall", "20")
    page.fill("#c-cm-per-px", "0.0035")
    page.click("#c-submit")
    page.wait_for_url(re.compile(r".*/trials/[0-9a-f]{16}$"))
    trial_id = page.url.rsplit("/", 1)[1]

    page.set_input_files("#upload-file", str(SAMPLE))
    cdp = page.context.new_cdp_session(page)  # a slow link, so the progress bar is seen moving
    cdp.send("Network.enable")
    cdp.send("Network.emulateNetworkConditions", {"offline": False, "latency": 0,
                                                  "downloadThroughput": -1,
                                                  "uploadThroughput": 4 * 1024 * 1024})
    page.evaluate("""() => {
        const bar = document.getElementById('upload-progress');
        window.seenProgress = [];
        new MutationObserver(() => window.seenProgress.push(bar.value)).observe(
            document.getElementById('upload-text'),
            {childList: true, characterData: true, subtree: true});
    }""")
    page.click("#upload-start")
    page.wait_for_function(
        "document.getElementById('upload-text').textContent.startsWith('uploaded')")
    cdp.send("Network.emulateNetworkConditions", {"offline": False, "latency": 0,
                                                  "downloadThroughput": -1, "uploadThroughput": -1})
    seen = page.evaluate("window.seenProgress")
    assert any(0 < value < 1 for value in seen), seen
    assert seen == sorted(seen)
    assert page.inner_text("#upload-text") == "uploaded: 1080 frames"
    assert page.eval_on_selector("#upload-progress", "bar => bar.value") == 1

    page.select_option("#process-preset", "balanced")
    assert page.is_checked("#process-then-fit")
    page.click("#process-start")
    page.wait_for_selector("#plot-vz[data-ready=true] canvas", timeout=180_000)

    with live_server.api() as client:
        trial = client.get(f"/api/v1/trials/{trial_id}").json()
        assert trial["tracks"] == [1] and trial["fits"] == [1]
        fit = client.get(f"/api/v1/trials/{trial_id}/fits/1").json()
    for name, key in (("k", "k_g_s2"), ("d1", "d1_cm"), ("v0", "v0_cm_s")):
        cell = page.locator(f"#fit-{name} td.value")
        assert float(cell.get_attribute("data-value")) == fit[key]
        assert _number(cell.inner_text()) == pytest.approx(fit[key], abs=fit["stderr"][key])
        error = page.locator(f"#fit-{name} td.err")
        assert float(error.get_attribute("data-value")) == fit["stderr"][key]
    assert page.inner_text("#fit-model-name") == fit["model"]
    assert page.inner_text("#fit-verdict").startswith(fit["status"])
    assert page.locator("#fit-candidates tbody tr").count() == len(fit["candidates"])
    for plot in ("z", "v", "a", "vz", "res"):
        assert page.locator(f"#plot-{plot} canvas").count() == 1
    assert "z = 0 at the surface" in page.inner_text("#cap-z")

    # frame viewer: the keyboard moves the slider, the frame and its time follow
    page.wait_for_function("document.getElementById('frame-image').naturalWidth > 0")
    page.focus("#frame-slider")
    page.keyboard.press("ArrowRight")
    page.wait_for_function(
        "document.getElementById('frame-label').textContent.startsWith('1 (t = ')")
    size = "img => [img.naturalWidth, img.naturalHeight]"
    assert page.eval_on_selector("#frame-image", size) == [20, 160]
    page.wait_for_function("document.getElementById('kymograph').naturalWidth > 0")
    assert page.eval_on_selector("#kymograph", size) == [1080, 160]
    links = page.eval_on_selector_all("#prov-h ~ * a, #downloads a",
                                      "as => as.map(a => a.getAttribute('href'))")
    assert f"/api/v1/trials/{trial_id}/recording" in links
    assert f"/web/api/trials/{trial_id}/tracks/1/file" in links
    assert f"/api/v1/trials/{trial_id}/tracks/1?format=csv" in links
    assert f"/api/v1/trials/{trial_id}/fits/1" in links
    screenshots(page, screenshot_dir, "trial")
    page.set_viewport_size({"width": WIDTHS["phone"], "height": 900})
    page.wait_for_timeout(300)
    assert page.evaluate("document.documentElement.scrollWidth") <= WIDTHS["phone"]
    page.set_viewport_size({"width": WIDTHS["desktop"], "height": 900})

    # the table shows the same fit
    page.goto(live_server.url + "/trials")
    row = page.locator(f"#trials tbody tr[data-trial-id='{trial_id}']")
    row.wait_for()
    assert float(row.locator("td.c-k").get_attribute("data-value")) == fit["k_g_s2"]
    assert float(row.locator("td.c-d1").get_attribute("data-value")) == fit["d1_cm"]
    assert "fit: succeeded" in row.inner_text()
    screenshots(page, screenshot_dir, "trials")

    # reprocess the selection: a new track (preset fast) and a new fit
    row.locator("input[type=checkbox]").check()
    page.select_option("#r-preset", "fast")
    page.click("#r-start")
    page.wait_for_function("document.getElementById('reprocess-log').textContent.includes('done')",
                           timeout=180_000)
    assert page.inner_text("#reprocess-log") == (
        f"{trial_id}: done (/api/v1/trials/{trial_id}/fits/2)")
    with live_server.api() as client:
        trial = client.get(f"/api/v1/trials/{trial_id}").json()
        assert (trial["tracks"], trial["fits"]) == ([1, 2], [1, 2])
        track = client.get(f"/api/v1/trials/{trial_id}/tracks/2?max_points=1").json()
        assert track["settings"]["preset"] == "fast"
        refit = client.get(f"/api/v1/trials/{trial_id}/fits/2").json()
    assert refit["track_version"] == 2
    page.wait_for_function(f"document.querySelector(\"tr[data-trial-id='{trial_id}'] td.c-k\")"
                           f".dataset.value == '{refit['k_g_s2']!r}'")

    page.goto(live_server.url + "/campaign")
    page.wait_for_function(
        "document.getElementById('campaign-status').textContent.includes('group')",
        timeout=120_000)
    synthetic = "; synthetic source: 1 of 1 (not measurements)" if trial["synthetic"] else ""
    assert page.inner_text("#campaign-status") == f"1 fitted trial(s) in 1 group(s){synthetic}."
    group = page.locator("#groups tbody tr").first
    assert group.locator("td").nth(0).inner_text() == STEEL
    page.wait_for_function("document.querySelectorAll('#figures figure[data-state]').length == 5",
                           timeout=180_000)
    states = page.eval_on_selector_all("#figures figure",
                                       "fs => fs.map(f => [f.id, f.dataset.state])")
    assert states == [[f"figure-fig{n}", "done"] for n in range(1, 6)]
    assert page.eval_on_selector("#figure-fig1 img", "img => img.naturalWidth") > 0
    vectors = page.eval_on_selector_all("#figure-fig2 figcaption a",
                                        "as => as.map(a => a.getAttribute('href'))")
    assert vectors == ["/api/v1/figures/fig2?format=svg", "/api/v1/figures/fig2?format=pdf"]
    screenshots(page, screenshot_dir, "campaign")
    assert page.failed_responses == []
    assert [e for e in page.console_errors if not e.startswith("Failed to load resource")] == []
