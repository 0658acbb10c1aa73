// One trial: metadata, provenance, frame viewer, kymograph, plots, fit, actions.
"use strict";

(function () {
  const root = document.getElementById("trial-root");
  const id = encodeURIComponent(root.dataset.trialId);
  const base = "/api/v1/trials/" + id;
  // samples drawn per plot (server-side decimation); ?max_points= overrides it
  const MAX_POINTS = Number(new URLSearchParams(location.search).get("max_points")) || 2000;
  let trial = null;

  function kv(list, pairs) {
    list.replaceChildren();
    pairs.forEach(function ([name, value, attrs]) {
      list.append(Lab.el("dt", { text: name }), Lab.el("dd", Object.assign({ text: value }, attrs || {})));
    });
  }

  function renderMeta(t) {
    const m = t.meta, p = m.projectile || {}, med = m.medium || {}, cam = m.camera || {}, rec = t.recording;
    kv(document.getElementById("meta"), [
      ["created", Lab.date(t.created)],
      ["projectile", (p.name || "") + (p.slug ? " (" + p.slug + ")" : "") + ", " + (p.shape || "") + ", D " + Lab.num(p.diameter_cm) + " cm"],
      ["mass", Lab.num(p.mass_g) + " g"],
      ["medium", (med.name || "") + (med.slug ? " (" + med.slug + ")" : "") + ", ρ " + Lab.num(med.density_g_cm3) + " g/cm³, μ " + Lab.num(med.mu)],
      ["drop", m.free_fall_cm != null ? "free fall " + Lab.num(m.free_fall_cm) + " cm" : "total " + Lab.num(m.total_drop_cm) + " cm"],
      ["camera", [[cam.cm_per_px, " cm/px"], [cam.stripe_pitch_cm, " cm stripe pitch"], [cam.frame_rate_hz, " Hz"], [cam.exposure_s, " s exposure"]]
        .filter(function (p) { return p[0] != null; }).map(function (p) { return Lab.num(p[0]) + p[1]; }).join(", ") || "no calibration given"],
      ["g", Lab.num(m.g_cm_s2) + " cm/s²"],
      ["recording", rec ? rec.n_frames + " frames " + rec.rows + "×" + rec.cols + " " + rec.dtype + ", " + Lab.num(rec.frame_rate_hz) + " Hz, source " + rec.source + ", dropped " + rec.dropped_frames + ", " + (rec.size_bytes / 1e6).toFixed(2) + " MB" : "none"],
      ["notes", m.notes || "–"],
    ]);
  }

  function renderFit(fit) {
    const table = document.getElementById("fit-params");
    const info = document.getElementById("fit-info");
    const cand = document.getElementById("fit-candidates");
    if (!fit) { table.hidden = true; cand.hidden = true; info.replaceChildren(); document.getElementById("fit-empty").hidden = false; return; }
    document.getElementById("fit-empty").hidden = true;
    document.getElementById("fit-version").textContent = "(version " + fit.version + ", track " + fit.track_version + ")";
    const se = fit.stderr || {};
    const params = { k: ["k_g_s2", "g/s²"], d1: ["d1_cm", "cm"], v0: ["v0_cm_s", "cm/s"], f0: ["f0_dyn", "dyn"] };
    table.tBodies[0].replaceChildren.apply(table.tBodies[0], Object.keys(params).map(function (name) {
      const key = params[name][0], value = Lab.value(fit, key), err = se[key];
      const shown = value === null || value === undefined ? "–"
        : (typeof value === "number" && !isFinite(value) ? Lab.num(value) : Lab.withErr(value, err).split(" ± ")[0]);
      return Lab.el("tr", { id: "fit-" + name }, [
        Lab.el("th", { scope: "row", text: name }),
        Lab.el("td", { class: "num value", text: shown, dataset: { value: value == null ? "" : value } }),
        Lab.el("td", { class: "num err", text: err ? Lab.num(err, 2) : "–", dataset: { value: err == null ? "" : err } }),
        Lab.el("td", { text: params[name][1] }),
      ]);
    }));
    table.hidden = false;
    const impact = fit.impact || {};
    kv(info, [
      ["model", fit.model, { id: "fit-model-name" }],
      ["verdict", Lab.verdict(fit.status, fit.reasons) || "–", { id: "fit-verdict", class: fit.status ? "verdict-" + fit.status : null }],
      ["success", String(fit.success) + (fit.message ? " (" + fit.message + ")" : "")],
      ["χ²/ν", Lab.num(fit.redchi)], ["BIC", Lab.num(fit.bic)], ["points", String(fit.n_points)],
      ["identifiable", String(fit.identifiable)],
      ["contact", "t " + Lab.num(impact.t_contact_s) + " s, v0 " + Lab.withErr(impact.v0_cm_s, impact.v0_err_cm_s) + " cm/s"],
      ["stop", impact.stopped ? "t " + Lab.num(impact.t_stop_s) + " s, depth " + Lab.num(impact.depth_cm) + " cm" : "not stopped in the recording"],
    ]);
    const candidates = fit.candidates || {};
    const names = Object.keys(candidates);
    if (names.length) {
      const best = Math.min.apply(null, names.map(function (n) { return candidates[n]; }).filter(function (v) { return v !== null; }));
      cand.tBodies[0].replaceChildren.apply(cand.tBodies[0], names.map(function (name) {
        const bic = candidates[name];
        return Lab.el("tr", { class: name === fit.model ? "chosen" : "" }, [
          Lab.el("td", { text: name + (name === fit.model ? " (chosen)" : "") }),
          Lab.el("td", { class: "num", text: Lab.num(bic, 6) }),
          Lab.el("td", { class: "num", text: bic === null ? "–" : Lab.num(bic - best, 4) })]);
      }));
      cand.hidden = false;
    } else cand.hidden = true;
  }

  function link(href, text, filename) {
    return Lab.el("a", { href: href, text: text, dataset: { download: filename || (decodeURIComponent(id) + "-" + text.split(" ")[0]) } });
  }

  async function renderProvenance(t) {
    const downloads = document.getElementById("downloads");
    downloads.replaceChildren();
    if (t.recording) downloads.append(Lab.el("li", {}, [link(base + "/recording", "recording (HDF5)")]));
    downloads.append(Lab.el("li", {}, [link(base, "trial metadata (JSON)")]));
    const tracks = document.querySelector("#tracks-table tbody");
    const fits = document.querySelector("#fits-table tbody");
    const [trackDocs, fitDocs] = await Promise.all([
      Promise.all(t.tracks.map(function (v) { return Lab.api(base + "/tracks/" + v + "?max_points=1"); })),
      Promise.all(t.fits.map(function (v) { return Lab.api(base + "/fits/" + v); })),
    ]);
    tracks.replaceChildren.apply(tracks, trackDocs.map(function (tr) {
      const settings = Lab.el("details", {}, [Lab.el("summary", { text: "settings" }), Lab.el("pre", { text: JSON.stringify({ settings: tr.settings, provenance: tr.provenance }, null, 1) })]);
      return Lab.el("tr", {}, [
        Lab.el("td", { text: String(tr.version) }), Lab.el("td", { text: Lab.date(tr.created) }),
        Lab.el("td", { text: tr.settings.preset || "–" }),
        Lab.el("td", { text: (tr.quality.n_valid != null ? tr.quality.n_valid : "?") + " / " + (tr.quality.n_frames != null ? tr.quality.n_frames : "?") }),
        Lab.el("td", { text: (tr.provenance || {}).software_version || "–" }),
        Lab.el("td", {}, [settings]),
        Lab.el("td", {}, [link("/web/api/trials/" + id + "/tracks/" + tr.version + "/file", "HDF5"), " ",
                          link(base + "/tracks/" + tr.version + "?format=csv", "CSV"), " ",
                          link(base + "/tracks/" + tr.version, "JSON")]),
      ]);
    }));
    fits.replaceChildren.apply(fits, fitDocs.map(function (f) {
      return Lab.el("tr", {}, [
        Lab.el("td", { text: String(f.version) }), Lab.el("td", { text: Lab.date(f.created) }),
        Lab.el("td", { text: f.model }), Lab.el("td", { class: "num", text: Lab.withErr(f.k_g_s2, (f.stderr || {}).k_g_s2) }),
        Lab.el("td", { class: "num", text: Lab.withErr(Lab.value(f, "d1_cm"), (f.stderr || {}).d1_cm) }),
        Lab.el("td", { text: String(f.track_version) + ", software " + (f.software_version || "–") }),
        Lab.el("td", {}, [link(base + "/fits/" + f.version, "JSON"), " ", link(base + "/fits/" + f.version + "?format=csv", "CSV")]),
      ]);
    }));
    return fitDocs.length ? fitDocs[fitDocs.length - 1] : null;
  }

  function timeMarks(impact, offset) {
    if (!impact) return [];
    return [{ x: impact.t_contact_s, label: "contact", color: "#b91c1c" },
            { x: impact.stopped ? impact.t_stop_s : null, label: "stop", color: "#15803d" }];
  }

  async function renderTrack(t, fit) {
    if (!t.tracks.length) { document.getElementById("plots-empty").hidden = false; return; }
    document.getElementById("plots-empty").hidden = true;
    const version = t.tracks[t.tracks.length - 1];
    const track = await Lab.api(base + "/tracks/" + version + "?max_points=" + MAX_POINTS);
    document.getElementById("track-version").textContent = "(version " + version + (track.every > 1 ? ", every " + track.every + "th sample shown" : "") + ")";
    const verdict = document.getElementById("track-verdict");
    verdict.textContent = (track.status ? "Verdict " + Lab.verdict(track.status, track.reasons) : "") +
      (track.stale ? " · made before the trial's metadata last changed (stale)" : "");
    verdict.className = track.status ? "verdict-" + track.status : "";
    const sameTrack = fit && fit.track_version === version && fit.impact;
    const impact = sameTrack ? fit.impact : null;
    const z0 = impact ? impact.z_contact_cm : 0;
    const z = track.z_cm.map(function (v) { return v === null ? null : v - z0; });
    document.getElementById("cap-z").textContent = impact ? "z(t), z = 0 at the surface (contact), band ±1σ" : "z(t) from the first frame (contact not located yet), band ±1σ";
    const marks = timeMarks(impact);
    Plots.draw(document.getElementById("plot-z"), { x: track.t_s, xlabel: "t (s)", ylabel: "z (cm)", marks: marks,
      series: [{ label: "z", values: z, err: track.z_err_cm }] });
    Plots.draw(document.getElementById("plot-v"), { x: track.t_s, xlabel: "t (s)", ylabel: "v (cm/s)", marks: marks,
      series: [{ label: "v", values: track.v_cm_s, err: track.v_err_cm_s }] });
    Plots.draw(document.getElementById("plot-a"), { x: track.t_s, xlabel: "t (s)", ylabel: "a (cm/s²)", marks: marks,
      series: [{ label: "a", values: track.a_cm_s2, err: track.a_err_cm_s2, color: Plots.colors[1] }] });
    return track;
  }

  // v(z): first the fitted curve over the track's own samples (fast), then the
  // samples the fit was made from, with the residuals (the server locates the impact again).
  function drawVz(c, fit, samples) {
    const vz = document.getElementById("plot-vz");
    const order = samples.depth.map(function (_, i) { return i; })
      .filter(function (i) { return samples.depth[i] !== null && samples.speed[i] !== null; })
      .sort(function (a, b) { return samples.depth[a] - samples.depth[b]; });
    const pick = function (values) { return values ? order.map(function (i) { return values[i]; }) : null; };
    const depth = pick(samples.depth), speed = pick(samples.speed), err = pick(samples.err);
    const joined = Plots.joined([[depth, speed], [c.curve_depth_cm, c.curve_speed_cm_s]]);
    const errJoined = err ? Plots.joined([[depth, err], [c.curve_depth_cm, c.curve_depth_cm.map(function () { return null; })]]) : null;
    const marks = [{ x: c.final_depth_cm, label: "stop " + Lab.num(c.final_depth_cm, 4) + " cm", color: "#15803d" }];
    Plots.draw(vz, { x: joined[0], xlabel: "depth (cm)", ylabel: "speed (cm/s)", marks: marks, series: [
      { label: samples.label, values: joined[1], err: errJoined ? errJoined[1] : null, points: true },
      { label: "fit " + fit.model, values: joined[2], spanGaps: true, color: Plots.colors[1] }] });
    return { depth: depth, order: order };
  }

  async function renderCurve(fit, track) {
    const vz = document.getElementById("plot-vz"), res = document.getElementById("plot-res");
    if (!fit) { vz.textContent = "No fit yet."; res.textContent = ""; return; }
    const path = "/web/api/trials/" + id + "/fits/" + fit.version + "/curve?max_points=" + MAX_POINTS;
    const model = await Lab.api(path + "&samples=false");
    const impact = fit.impact;
    if (track && impact && track.version === fit.track_version) {
      const inside = function (t) { return t >= impact.t_contact_s && (!impact.stopped || t <= impact.t_stop_s); };
      const keep = track.t_s.map(function (t, i) { return inside(t) && track.valid[i] ? i : -1; }).filter(function (i) { return i >= 0; });
      drawVz(model, fit, { label: "track samples", depth: keep.map(function (i) { return track.z_cm[i] === null ? null : impact.z_contact_cm - track.z_cm[i]; }),
                           speed: keep.map(function (i) { return track.v_cm_s[i] === null ? null : -track.v_cm_s[i]; }),
                           err: keep.map(function (i) { return track.v_err_cm_s[i]; }) });
      vz.dataset.ready = "model";
    } else { vz.textContent = "computing v(z)…"; }
    res.textContent = "computing the residuals…";
    const c = await Lab.api(path);
    const drawn = drawVz(c, fit, { label: "fitted samples", depth: c.depth_cm, speed: c.speed_cm_s, err: c.speed_err_cm_s });
    const pick = function (values) { return values ? drawn.order.map(function (i) { return values[i]; }) : null; };
    Plots.draw(res, { x: drawn.depth, xlabel: "depth (cm)", ylabel: "residual (cm/s)", marks: [], series: [
      { label: "residual", values: pick(c.residual_cm_s), err: pick(c.speed_err_cm_s), points: true, color: Plots.colors[2] }] });
    vz.dataset.ready = "true";
  }

  // -- frame viewer and kymograph ------------------------------------------------
  let frameTimer = null, frameWanted = 0, frameShown = -1, frameBusy = false;
  function setupFrames(t) {
    if (!t.recording) return;
    document.getElementById("frames-empty").hidden = true;
    document.getElementById("frames").hidden = false;
    const n = t.recording.n_frames;
    const slider = document.getElementById("frame-slider"), number = document.getElementById("frame-number");
    slider.max = String(n - 1); number.max = String(n - 1);
    const go = function (i) {
      i = Math.max(0, Math.min(n - 1, Math.round(Number(i) || 0)));
      slider.value = String(i); number.value = String(i); frameWanted = i;
      clearTimeout(frameTimer); frameTimer = setTimeout(showFrame, 30);
    };
    slider.addEventListener("input", function () { go(slider.value); });
    number.addEventListener("change", function () { go(number.value); });
    document.getElementById("frame-prev").addEventListener("click", function () { go(frameWanted - 1); });
    document.getElementById("frame-next").addEventListener("click", function () { go(frameWanted + 1); });
    go(0);
    Lab.image(document.getElementById("kymograph"), "/web/api/trials/" + id + "/kymograph.png").then(function (headers) {
      document.getElementById("kymo-caption").textContent = "Kymograph: rows (down) against time (right), " +
        Lab.num(Number(headers.get("X-T-Start-S"))) + "–" + Lab.num(Number(headers.get("X-T-End-S"))) + " s, every " + headers.get("X-Every") + " frame(s); the stripes stop at rest.";
    }).catch(Lab.error);
  }
  async function showFrame() {
    if (frameBusy || frameWanted === frameShown) return;
    frameBusy = true;
    const i = frameWanted;
    try {
      const headers = await Lab.image(document.getElementById("frame-image"), "/web/api/trials/" + id + "/frames/" + i + ".png");
      frameShown = i;
      document.getElementById("frame-label").textContent = i + " (t = " + (Number(headers.get("X-Frame-Time-S")) * 1e3).toFixed(4) + " ms)";
    } catch (err) { Lab.error(err); frameShown = i; }
    finally { frameBusy = false; if (frameWanted !== frameShown) showFrame(); }
  }

  // -- actions -------------------------------------------------------------------
  const jobBar = document.getElementById("job-progress"), jobText = document.getElementById("job-text");
  function showJob(job) {
    jobBar.value = job.progress;
    jobText.textContent = job.kind + " " + job.status + " " + Math.round(job.progress * 100) + "%";
  }
  async function runFit() {
    const model = document.getElementById("fit-model").value || "auto";
    const job = await Lab.api(base + "/fits", { method: "POST", json: { model: model } });
    showJob(job);
    return Lab.waitJob(job.job_id, showJob);
  }
  document.getElementById("process-form").addEventListener("submit", async function (event) {
    event.preventDefault();
    const button = document.getElementById("process-start"); button.disabled = true;
    try {
      const job = await Lab.api(base + "/tracks", { method: "POST", json: { preset: document.getElementById("process-preset").value } });
      showJob(job);
      await Lab.waitJob(job.job_id, showJob);
      if (document.getElementById("process-then-fit").checked) await runFit();
      jobText.textContent += " · done";
      await load();
    } catch (err) { Lab.error(err); jobText.textContent = Lab.errorText(err); }
    finally { button.disabled = false; }
  });
  document.getElementById("fit-start").addEventListener("click", async function () {
    try { await runFit(); jobText.textContent += " · done"; await load(); }
    catch (err) { Lab.error(err); jobText.textContent = Lab.errorText(err); }
  });
  document.getElementById("upload-form").addEventListener("submit", async function (event) {
    event.preventDefault();
    const file = document.getElementById("upload-file").files[0];
    if (!file) { Lab.message("Choose a recording file first.", "error"); return; }
    const limit = Number(document.body.dataset.maxUploadBytes);
    if (limit && file.size > limit) { Lab.message("The file (" + file.size + " bytes) exceeds this server's upload limit of " + limit + " bytes.", "error"); return; }
    const name = file.name.toLowerCase();
    const type = name.endsWith(".npy") ? "application/x-npy" : (name.endsWith(".tif") || name.endsWith(".tiff")) ? "image/tiff" : "application/x-hdf5";
    const interval = document.getElementById("upload-interval").value;
    const bar = document.getElementById("upload-progress"), text = document.getElementById("upload-text");
    const path = base + "/recording" + (interval ? "?frame_interval_s=" + encodeURIComponent(interval) : "");
    try {
      const summary = await Lab.upload(path, file, type, function (fraction, loaded, total) {
        bar.value = fraction; text.textContent = Math.round(fraction * 100) + "% (" + (loaded / 1e6).toFixed(2) + " of " + (total / 1e6).toFixed(2) + " MB)";
      });
      bar.value = 1; text.textContent = "uploaded: " + summary.n_frames + " frames";
      await load();
    } catch (err) { Lab.error(err); text.textContent = Lab.errorText(err); }
  });

  let framesReady = false;
  async function load() {
    try {
      trial = await Lab.api(base);
    } catch (err) {
      Lab.error(err);
      document.getElementById("meta").replaceChildren(Lab.el("dt", { text: "error" }), Lab.el("dd", { text: Lab.errorText(err) }));
      return;
    }
    renderMeta(trial);
    try {
      const fit = trial.fits.length ? await Lab.api(base + "/fits/" + trial.fits[trial.fits.length - 1]) : null;
      renderFit(fit);
      const track = await renderTrack(trial, fit);
      // the frames after the plots: the first one reads the whole recording
      if (!framesReady && trial.recording) { setupFrames(trial); framesReady = true; }
      await Promise.all([renderCurve(fit, track), renderProvenance(trial)]);
    } catch (err) {
      Lab.error(err);
      if (!framesReady && trial.recording) { setupFrames(trial); framesReady = true; }
    }
  }
  load();
})();
