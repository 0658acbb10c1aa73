// The trials table: filters, sorting and pages in the URL; create; reprocess a selection.
"use strict";

(function () {
  const state = { sort: "created", order: "desc", offset: 0, limit: 25, projectile: "", medium: "",
                  created_from: "", created_to: "" };
  const selected = new Set();
  const form = document.getElementById("filters");
  const body = document.querySelector("#trials tbody");

  function readUrl() {
    const params = new URLSearchParams(location.search);
    Object.keys(state).forEach(function (name) {
      if (params.has(name)) state[name] = ["offset", "limit"].includes(name) ? Number(params.get(name)) : params.get(name);
    });
    document.getElementById("f-projectile").value = state.projectile;
    document.getElementById("f-medium").value = state.medium;
    document.getElementById("f-from").value = state.created_from;
    document.getElementById("f-to").value = state.created_to;
    document.getElementById("f-limit").value = String(state.limit);
  }

  function query() {
    const params = new URLSearchParams();
    Object.entries(state).forEach(function ([name, value]) { if (value !== "" && value !== null) params.set(name, value); });
    return params.toString();
  }

  function cell(text, attrs) { return Lab.el("td", Object.assign({ text: text }, attrs || {})); }

  function jobCell(job) {
    if (!job) return cell("–");
    const text = job.kind + ": " + job.status + (job.status === "running" ? " " + Math.round(job.progress * 100) + "%" : "");
    return cell(text, { class: "status-" + job.status, title: job.error || "" });
  }

  function row(trial) {
    const fit = trial.fit || {};
    const box = Lab.el("input", { type: "checkbox", "aria-label": "select trial " + trial.trial_id,
                                  dataset: { trialId: trial.trial_id } });
    box.checked = selected.has(trial.trial_id);
    box.addEventListener("change", function () { if (box.checked) selected.add(trial.trial_id); else selected.delete(trial.trial_id); });
    const link = Lab.el("a", { href: "/trials/" + trial.trial_id, text: Lab.date(trial.created) });
    return Lab.el("tr", { dataset: { trialId: trial.trial_id } }, [
      Lab.el("td", {}, [box]),
      Lab.el("td", {}, [link]),
      cell(trial.projectile_name || trial.projectile || "–", { title: trial.projectile || "", class: "c-projectile" }),
      cell(trial.medium_name || trial.medium || "–", { title: trial.medium || "", class: "c-medium" }),
      cell(Lab.num(trial.free_fall_cm), { class: "num" }),
      cell(Lab.withErr(fit.v0_cm_s, fit.v0_err_cm_s), { class: "num" }),
      cell(Lab.num(fit.depth_cm), { class: "num" }),
      cell(Lab.withErr(fit.k_g_s2, fit.k_err_g_s2), { class: "num c-k", dataset: { value: fit.k_g_s2 == null ? "" : fit.k_g_s2 } }),
      cell(Lab.withErr(Lab.value(fit, "d1_cm"), fit.d1_err_cm), { class: "num c-d1", dataset: { value: Lab.value(fit, "d1_cm") == null ? "" : Lab.value(fit, "d1_cm") } }),
      cell((fit.model || "–") + (fit.status ? " · " + fit.status : ""),
           { class: fit.status ? "verdict-" + fit.status : null, title: Lab.verdict(fit.status, fit.reasons) || null }),
      jobCell(trial.job),
    ]);
  }

  async function load() {
    const asked = query();
    history.replaceState(null, "", "/trials?" + asked);
    let page;
    try { page = await Lab.api("/web/api/trials?" + asked); }
    catch (err) { Lab.error(err); body.replaceChildren(Lab.el("tr", {}, [Lab.el("td", { colspan: 11, text: Lab.errorText(err) })])); return; }
    if (asked !== query()) return;  // a newer request is under way
    document.querySelectorAll("#trials th button[data-sort]").forEach(function (button) {
      const th = button.parentElement;
      if (button.dataset.sort === state.sort) th.setAttribute("aria-sort", state.order === "asc" ? "ascending" : "descending");
      else th.removeAttribute("aria-sort");
    });
    body.replaceChildren.apply(body, page.data.map(row));
    if (!page.data.length) body.append(Lab.el("tr", {}, [Lab.el("td", { colspan: 11, class: "muted", text: "No trials match." })]));
    const first = page.count ? page.offset + 1 : 0;
    const last = page.offset + page.data.length;
    document.getElementById("count").textContent = "(" + page.count + ")";
    document.getElementById("page-info").textContent = first + "–" + last + " of " + page.count;
    document.getElementById("prev").disabled = page.offset <= 0;
    document.getElementById("next").disabled = last >= page.count;
  }

  form.addEventListener("submit", function (event) {
    event.preventDefault();
    state.projectile = document.getElementById("f-projectile").value;
    state.medium = document.getElementById("f-medium").value;
    state.created_from = document.getElementById("f-from").value;
    state.created_to = document.getElementById("f-to").value;
    state.limit = Number(document.getElementById("f-limit").value);
    state.offset = 0;
    load();
  });
  form.addEventListener("reset", function () {
    setTimeout(function () { form.requestSubmit(); }, 0);
  });
  document.querySelectorAll("#trials th button[data-sort]").forEach(function (button) {
    button.addEventListener("click", function () {
      if (state.sort === button.dataset.sort) state.order = state.order === "asc" ? "desc" : "asc";
      else { state.sort = button.dataset.sort; state.order = "asc"; }
      state.offset = 0;
      load();
    });
  });
  document.getElementById("prev").addEventListener("click", function () { state.offset = Math.max(0, state.offset - state.limit); load(); });
  document.getElementById("next").addEventListener("click", function () { state.offset += state.limit; load(); });

  function numberOrNull(id) {
    const value = document.getElementById(id).value;
    return value === "" ? null : Number(value);
  }

  document.getElementById("create").addEventListener("submit", async function (event) {
    event.preventDefault();
    const camera = {};
    [["cm_per_px", "c-cm-per-px"], ["stripe_pitch_cm", "c-pitch"], ["frame_rate_hz", "c-rate"]].forEach(function ([name, id]) {
      const value = numberOrNull(id); if (value !== null) camera[name] = value;
    });
    const payload = { projectile: document.getElementById("c-projectile").value,
                      medium: document.getElementById("c-medium").value,
                      free_fall_cm: numberOrNull("c-free-fall"), camera: camera,
                      notes: document.getElementById("c-notes").value };
    try {
      const trial = await Lab.api("/api/v1/trials", { method: "POST", json: payload });
      location.href = "/trials/" + trial.trial_id;
    } catch (err) { Lab.error(err); }
  });

  document.getElementById("reprocess").addEventListener("submit", async function (event) {
    event.preventDefault();
    const log = document.getElementById("reprocess-log");
    const ids = Array.from(selected);
    if (!ids.length) { Lab.message("Select trials in the table first.", "error"); return; }
    const preset = document.getElementById("r-preset").value;
    const model = document.getElementById("r-model").value || "auto";
    log.replaceChildren();
    for (const id of ids) {
      const line = Lab.el("li", { text: id + ": processing (" + preset + ")…" });
      log.append(line);
      try {
        const job = await Lab.api("/api/v1/trials/" + id + "/tracks", { method: "POST", json: { preset: preset } });
        await Lab.waitJob(job.job_id, function (j) { line.textContent = id + ": process " + j.status + " " + Math.round(j.progress * 100) + "%"; });
        const fitJob = await Lab.api("/api/v1/trials/" + id + "/fits", { method: "POST", json: { model: model } });
        const done = await Lab.waitJob(fitJob.job_id, function (j) { line.textContent = id + ": fit " + j.status; });
        line.textContent = id + ": done (" + done.result_url + ")";
      } catch (err) { line.textContent = id + ": " + Lab.errorText(err); Lab.error(err); }
    }
    load();
  });

  readUrl();
  load();
})();
