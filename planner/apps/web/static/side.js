/* The side view: every slot seen across the layer axis (for altitude layers: from the
   South, East against height), both axes at one scale, each layer's height labelled. */
"use strict";
const SideView = {
  draw(plan) {
    const svg = document.getElementById("side");
    svg.replaceChildren();
    if (!plan || !plan.target || !plan.uavs.length) return;
    const W = 520, H = 320, pad = { l: 62, r: 150, t: 12, b: 36 };
    const xs = plan.uavs.map(u => u.side_m).concat([0]);
    const hs = plan.uavs.map(u => u.height_m).concat([plan.target_height_m]);
    let [x0, x1] = [Math.min(...xs), Math.max(...xs)];
    let [y0, y1] = [Math.min(0, ...hs), Math.max(...hs)];
    const span = Math.max(x1 - x0, y1 - y0, 1) * 0.06;
    x0 -= span; x1 += span; y1 += span;
    const k = Math.min((W - pad.l - pad.r) / (x1 - x0), (H - pad.t - pad.b) / (y1 - y0));
    const X = x => pad.l + (x - x0) * k, Y = y => H - pad.b - (y - y0) * k;
    const step = niceStep(Math.max(x1 - x0, y1 - y0), 6);
    for (let v = Math.ceil(x0 / step) * step; v <= x1; v += step) {
      svg.append(el("line", { x1: X(v), x2: X(v), y1: Y(y0), y2: Y(y0) + 4, stroke: "#33404e" }));
      svg.append(el("text", { x: X(v), y: Y(y0) + 14, "text-anchor": "middle" }, `${v}`));
    }
    for (let v = Math.ceil(y0 / step) * step; v <= y1; v += step) {
      svg.append(el("line", { x1: X(x0) - 4, x2: X(x1), y1: Y(v), y2: Y(v), stroke: "#e3e8ed" }));
      svg.append(el("text", { x: X(x0) - 6, y: Y(v) + 3, "text-anchor": "end" }, `${v}`));
    }
    svg.append(el("line", { x1: X(x0), x2: X(x1), y1: Y(0), y2: Y(0), stroke: "#8a6d3b" }));
    svg.append(el("text", { x: X(x1) + 4, y: Y(0) + 3 }, `origin, ${fmt(plan.origin.alt_amsl_m, 0)} m AMSL`));
    for (const q of plan.layers) {
      if (q.height_m === null) continue;
      svg.append(el("line", { x1: X(x0), x2: X(x1), y1: Y(q.height_m), y2: Y(q.height_m),
        stroke: layerColour(q.index), "stroke-dasharray": "4 3" }));
      svg.append(el("text", { x: X(x1) + 4, y: Y(q.height_m) + 3, fill: layerColour(q.index),
        class: "layer-label" }, `layer ${q.index}: ${fmt(q.height_m, 0)} m (${fmt(q.alt_amsl_m, 0)} m AMSL)`));
    }
    for (const u of plan.uavs) {
      const dot = el("circle", { cx: X(u.side_m), cy: Y(u.height_m), r: 4, fill: layerColour(u.layer),
        class: "side-slot", "data-uav": u.id });
      dot.append(el("title", {}, `UAV ${u.id}: ${fmt(u.height_m, 1)} m above the origin`));
      svg.append(dot);
    }
    svg.append(el("text", { x: X(0), y: Y(plan.target_height_m) + 5, "text-anchor": "middle",
      fill: "#c62828", "font-size": "16" }, "✛"));
    svg.append(el("text", { x: X(x1) + 4, y: Y(plan.target_height_m) + 3, fill: "#c62828" },
      `target: ${fmt(plan.target_height_m, 0)} m`));
    svg.append(el("text", { x: (X(x0) + X(x1)) / 2, y: H - 4, "text-anchor": "middle" },
      `${plan.side_axis_label} [m]`));
    const yl = el("text", { x: 12, y: (Y(y0) + Y(y1)) / 2, "text-anchor": "middle",
      transform: `rotate(-90 12 ${(Y(y0) + Y(y1)) / 2})` }, `${plan.height_label} [m]`);
    svg.append(yl);
    document.getElementById("side-caption").textContent =
      `side view, to scale (1 : 1), ${plan.side_title}`;
  },
};
