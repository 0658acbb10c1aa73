// The campaign: joint fits with the consistency verdict, exponents beside the paper's, Figs. 1-5
// (PNG shown, SVG and PDF linked). Only usable fits count: the trials left out are listed with why.
"use strict";

(async function () {
  const status = document.getElementById("campaign-status");
  const cell = function (text, attrs) { return Lab.el("td", Object.assign({ text: text }, attrs || {})); };
  try {
    const c = await Lab.api("/web/api/campaign");
    const leftOut = {};
    (c.left_out || []).forEach(function (t) { leftOut[t.reason] = (leftOut[t.reason] || 0) + 1; });
    const reasons = Object.keys(leftOut).sort().map(function (r) { return leftOut[r] + " " + r; });
    status.textContent = c.n_trials + " fitted trial(s) in " + c.groups.length + " group(s)"
      + (reasons.length ? "; left out: " + reasons.join(", ") : "")
      + (c.n_synthetic ? "; synthetic source: " + c.n_synthetic + " of " + c.n_trials + " (not measurements)" : "") + ".";
    const groups = document.querySelector("#groups tbody");
    groups.replaceChildren.apply(groups, c.groups.map(function (g) {
      const verdict = g.consistent === null || g.consistent === undefined ? "–" : (g.consistent ? "○ yes" : "× no");
      return Lab.el("tr", {}, [cell(g.projectile || "–"), cell(g.medium || "–"), cell(String(g.n_trials), { class: "num" }),
        cell(Lab.withErr(g.k_g_s2, g.k_err_g_s2), { class: "num" }), cell(Lab.withErr(Lab.value(g, "d1_cm"), g.d1_err_cm), { class: "num" }),
        cell(verdict, { class: g.consistent ? "ok" : "bad", title: g.consistent ? "consistent" : "not consistent" }),
        cell(Lab.num(g.predicted_k_g_s2), { class: "num" }), cell(Lab.num(g.predicted_d1_cm), { class: "num" }),
        cell(g.n_synthetic ? g.n_synthetic + " of " + g.n_trials : "–", { class: g.n_synthetic ? "synthetic" : "muted" })]);
    }));
    if (!c.groups.length) groups.append(Lab.el("tr", {}, [cell("No fitted trials yet.", { colspan: 9, class: "muted" })]));
    const exps = document.querySelector("#exponents tbody");
    exps.replaceChildren.apply(exps, c.scalings.map(function (s) {
      const measured = s.exponent === null ? "not enough groups" : Lab.withErr(s.exponent, s.exponent_err);
      return Lab.el("tr", {}, [cell(s.label), cell(measured, { class: "num" }), cell(Lab.num(s.paper_exponent), { class: "num" })]);
    }));
    const skipped = document.getElementById("skipped");
    skipped.replaceChildren.apply(skipped, (c.left_out || []).concat(c.skipped).map(function (s) { return Lab.el("li", { text: "left out " + s.trial_id + ": " + s.reason }); }));
  } catch (err) { Lab.error(err); status.textContent = Lab.errorText(err); }

  const box = document.getElementById("figures");
  try {
    const list = await Lab.api("/api/v1/figures");
    const items = list.data.map(function (fig) {
      const img = Lab.el("img", { alt: fig.name + ": " + fig.title, hidden: true });
      const caption = Lab.el("figcaption", { text: fig.name + ": drawing…" });
      const figure = Lab.el("figure", { id: "figure-" + fig.name }, [img, caption]);
      box.append(figure);
      return { fig: fig, img: img, caption: caption, figure: figure };
    });
    for (const item of items) {  // one at a time: each figure re-reads the campaign
      try {
        await Lab.image(item.img, item.fig.url);
        item.img.hidden = false;
        item.caption.textContent = item.fig.name + ". " + item.fig.title + " ";
        ["svg", "pdf"].forEach(function (format) {  // vector files for publication
          item.caption.append(Lab.el("a", { href: item.fig.url + "?format=" + format, text: format.toUpperCase(),
                                            class: "figure-" + format, download: item.fig.name + "." + format }), " ");
        });
        item.figure.dataset.state = "done";
      } catch (err) {
        item.img.remove();
        item.caption.textContent = item.fig.name + ": " + Lab.errorText(err);
        item.figure.dataset.state = "error";
      }
    }
  } catch (err) { Lab.error(err); }
})();
