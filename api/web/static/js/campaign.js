// The campaign: joint fits with the consistency verdict, exponents beside the paper's, Figs. 1-5.
"use strict";

(async function () {
  const status = document.getElementById("campaign-status");
  const cell = function (text, attrs) { return Lab.el("td", Object.assign({ text: text }, attrs || {})); };
  try {
    const c = await Lab.api("/web/api/campaign");
    status.textContent = c.n_trials + " fitted trial(s) in " + c.groups.length + " group(s).";
    const groups = document.querySelector("#groups tbody");
    groups.replaceChildren.apply(groups, c.groups.map(function (g) {
      const verdict = g.consistent === null || g.consistent === undefined ? "–" : (g.consistent ? "○ yes" : "× no");
      return Lab.el("tr", {}, [cell(g.projectile || "–"), cell(g.medium || "–"), cell(String(g.n_trials), { class: "num" }),
        cell(Lab.withErr(g.k, g.k_err), { class: "num" }), cell(g.d1 === null ? "∞" : Lab.withErr(g.d1, g.d1_err), { class: "num" }),
        cell(verdict, { class: g.consistent ? "ok" : "bad", title: g.consistent ? "consistent" : "not consistent" }),
        cell(Lab.num(g.predicted_k), { class: "num" }), cell(Lab.num(g.predicted_d1), { class: "num" })]);
    }));
    if (!c.groups.length) groups.append(Lab.el("tr", {}, [cell("No fitted trials yet.", { colspan: 8, class: "muted" })]));
    const exps = document.querySelector("#exponents tbody");
    exps.replaceChildren.apply(exps, c.scalings.map(function (s) {
      const measured = s.exponent === null ? "not enough groups" : Lab.withErr(s.exponent, s.exponent_err);
      return Lab.el("tr", {}, [cell(s.label), cell(measured, { class: "num" }), cell(Lab.num(s.paper_exponent), { class: "num" })]);
    }));
    const skipped = document.getElementById("skipped");
    skipped.replaceChildren.apply(skipped, c.skipped.map(function (s) { return Lab.el("li", { text: "left out " + s.trial_id + ": " + s.reason }); }));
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
        item.caption.textContent = item.fig.name + ". " + item.fig.title;
        item.figure.dataset.state = "done";
      } catch (err) {
        item.img.remove();
        item.caption.textContent = item.fig.name + ": " + Lab.errorText(err);
        item.figure.dataset.state = "error";
      }
    }
  } catch (err) { Lab.error(err); }
})();
