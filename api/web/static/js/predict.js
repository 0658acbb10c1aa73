// Predictions: final depth, stop time and v(depth) from materials or from m, k, d1, v0.
"use strict";

(function () {
  const form = document.getElementById("predict");
  const byMaterials = document.getElementById("by-materials"), byParameters = document.getElementById("by-parameters");
  function mode() { return form.querySelector("input[name=mode]:checked").value; }
  function sync() {
    const materials = mode() === "materials";
    byMaterials.disabled = !materials; byMaterials.hidden = !materials;
    byParameters.disabled = materials; byParameters.hidden = materials;
  }
  form.querySelectorAll("input[name=mode]").forEach(function (radio) { radio.addEventListener("change", sync); });
  sync();
  const value = function (id) { const v = document.getElementById(id).value; return v === "" ? null : Number(v); };

  form.addEventListener("submit", async function (event) {
    event.preventDefault();
    let path, payload;
    if (mode() === "materials") {
      path = "/api/v1/predictions/materials";
      payload = { projectile: document.getElementById("p-projectile").value, medium: document.getElementById("p-medium").value, n_points: 300 };
      payload[document.getElementById("p-height-kind").value] = value("p-height");
    } else {
      path = "/api/v1/predictions/parameters";
      payload = { mass_g: value("p-m"), k_g_s2: value("p-k"), d1_cm: value("p-d1"), v0_cm_s: value("p-v0"), f0_dyn: value("p-f0") || 0, n_points: 300 };
    }
    let answer;
    try { answer = await Lab.api(path, { method: "POST", json: payload }); }
    catch (err) { Lab.error(err); return; }
    const section = document.getElementById("answer");
    section.hidden = false;
    section.dataset.seq = String(Number(section.dataset.seq || 0) + 1);
    section.dataset.mode = mode();
    const list = document.getElementById("answer-values");
    list.replaceChildren();
    [["final depth", answer.depth_cm, "cm", "answer-depth"], ["stop time", answer.stop_time_s, "s", "answer-stop"],
     ["impact speed v0", answer.v0_cm_s, "cm/s", "answer-v0"], ["k", answer.k_g_s2, "g/s²", "answer-k"],
     ["d1", answer.d1_cm, "cm", "answer-d1"], ["mass", answer.mass_g, "g", "answer-m"],
     ["empirical depth (Eq. 12)", answer.empirical_depth_cm, "cm", "answer-empirical"]].forEach(function ([name, v, unit, id]) {
      if (v === undefined || (v === null && id === "answer-empirical")) return;
      const shown = v === null ? (name === "d1" ? "∞" : "never stops") : Lab.num(v, 6) + " " + unit;
      list.append(Lab.el("dt", { text: name }), Lab.el("dd", { id: id, text: shown, dataset: { value: v === null ? "" : v } }));
    });
    const tr = answer.trajectory;
    // v(depth) up to the stop: the trajectory rests at the final depth afterwards
    const depth = [], speed = [];
    tr.depth_cm.forEach(function (d, i) {
      if (d === null || (depth.length && d <= depth[depth.length - 1])) return;
      depth.push(d); speed.push(tr.speed_cm_s[i]);
    });
    const marks = [{ x: answer.depth_cm, label: "stop", color: "#15803d" }];
    Plots.draw(document.getElementById("plot-pvz"), { x: depth, xlabel: "depth (cm)", ylabel: "speed (cm/s)", marks: marks,
      series: [{ label: "v(depth)", values: speed }] });
    Plots.draw(document.getElementById("plot-pzt"), { x: tr.t_s, xlabel: "t since contact (s)", ylabel: "depth (cm)",
      marks: [{ x: answer.stop_time_s, label: "stop", color: "#15803d" }], series: [{ label: "depth", values: tr.depth_cm, color: Plots.colors[1] }] });
  });
})();
