// Plots with the vendored uPlot: lines with ±1σ bands, point series, vertical markers.
"use strict";

const Plots = {
  colors: ["#1f5fa8", "#c2410c", "#15803d", "#7c3aed"],
  instances: new Map(),
};

// A uPlot plugin drawing dashed vertical lines with labels at given x values.
Plots.markers = function (marks) {
  return {
    hooks: {
      draw: [function (u) {
        const ctx = u.ctx;
        ctx.save();
        marks.forEach(function (mark) {
          if (mark.x === null || mark.x === undefined || !isFinite(mark.x)) return;
          const x = Math.round(u.valToPos(mark.x, "x", true));
          if (x < u.bbox.left || x > u.bbox.left + u.bbox.width) return;
          ctx.strokeStyle = mark.color || "#444";
          ctx.setLineDash([5, 4]);
          ctx.lineWidth = 1.5 * devicePixelRatio;
          ctx.beginPath(); ctx.moveTo(x, u.bbox.top); ctx.lineTo(x, u.bbox.top + u.bbox.height); ctx.stroke();
          ctx.setLineDash([]);
          ctx.fillStyle = mark.color || "#444";
          ctx.font = (11 * devicePixelRatio) + "px sans-serif";
          const nearRight = x > u.bbox.left + u.bbox.width - ctx.measureText(mark.label).width - 8 * devicePixelRatio;
          ctx.textAlign = nearRight ? "right" : "left";
          ctx.fillText(mark.label, x + (nearRight ? -4 : 4) * devicePixelRatio, u.bbox.top + 12 * devicePixelRatio);
        });
        ctx.restore();
      }],
    },
  };
};

function add(values, err, sign) {
  return values.map(function (v, i) {
    const e = err ? err[i] : null;
    return v === null || e === null || e === undefined ? null : v + sign * e;
  });
}

// spec: {x, xlabel, ylabel, series: [{label, values, err, points, color}], marks, height}
Plots.draw = function (container, spec) {
  const old = Plots.instances.get(container);
  if (old) old.destroy();
  container.textContent = "";
  const data = [spec.x];
  const series = [{ label: spec.xlabel }];
  const bands = [];
  spec.series.forEach(function (s, i) {
    const color = s.color || Plots.colors[i % Plots.colors.length];
    data.push(s.values);
    const own = data.length - 1;
    series.push({
      label: s.label, stroke: color, width: s.points ? 0 : 1.5, spanGaps: !!s.spanGaps,
      points: s.points ? { show: true, size: 4, fill: color, stroke: color } : { show: false },
      paths: s.points ? function () { return null; } : undefined,
    });
    if (s.err) {
      data.push(add(s.values, s.err, +1), add(s.values, s.err, -1));
      const fill = color + "33";
      series.push({ label: s.label + " +1σ", stroke: "transparent", points: { show: false }, width: 0, band: true, spanGaps: !!s.spanGaps });
      series.push({ label: s.label + " −1σ", stroke: "transparent", points: { show: false }, width: 0, band: true, spanGaps: !!s.spanGaps });
      bands.push({ series: [own + 1, own + 2], fill: fill });
    }
  });
  const width = Math.max(280, container.clientWidth || 600);
  const opts = {
    width: width, height: spec.height || 260,
    series: series, bands: bands,
    scales: { x: { time: false } },
    axes: [{ label: spec.xlabel, size: 40 }, { label: spec.ylabel, size: 70 }],
    cursor: { drag: { x: true, y: false } },
    legend: { live: true },
    plugins: [Plots.markers(spec.marks || [])],
  };
  const plot = new uPlot(opts, data, container);
  // the band edges are series too: keep them out of the legend
  const rows = plot.root.querySelectorAll(".u-legend .u-series");
  series.forEach(function (s, i) { if (s.band && rows[i]) rows[i].style.display = "none"; });
  Plots.instances.set(container, plot);
  return plot;
};

// Two series with different x (both ascending) on one plot: uPlot.join aligns them.
Plots.joined = function (pairs) { return uPlot.join(pairs); };

window.addEventListener("resize", function () {
  Plots.instances.forEach(function (plot, container) {
    const width = Math.max(280, container.clientWidth || 600);
    if (Math.abs(width - plot.width) > 2) plot.setSize({ width: width, height: plot.height });
  });
});
