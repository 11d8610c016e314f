/* The consensus live: each node's global-cost estimate and disagreement against the
   round (uPlot), one series per node with a legend. */
"use strict";
const Charts = {
  rows: [], nodes: [], plots: {}, dirty: false, limit: 20000,

  add(rows) {
    if (!rows.length) return;
    this.rows.push(...rows);
    if (this.rows.length > this.limit) this.rows.splice(0, this.rows.length - this.limit);
    this.dirty = true;
  },

  data(column) {
    const rounds = [...new Set(this.rows.map(r => r[1]))].sort((a, b) => a - b);
    const index = new Map(rounds.map((r, i) => [r, i]));
    const series = this.nodes.map(() => new Array(rounds.length).fill(null));
    const col = new Map(this.nodes.map((n, i) => [n, i]));
    for (const r of this.rows) {
      const v = r[column];
      if (v === null || (column === 4 && !(v > 0))) continue;
      series[col.get(r[0])][index.get(r[1])] = v;
    }
    return [rounds, ...series];
  },

  make(id, title, log) {
    const box = document.getElementById(id);
    box.replaceChildren();
    const n = this.nodes.length;
    const series = [{ label: "round" }].concat(this.nodes.map((node, k) => ({
      label: `UAV ${node}`, stroke: nodeColour(k, n), width: 1.2, spanGaps: true,
      points: { show: true, size: 3 },
      value: (u, v) => (v === null ? "–" : log ? v.toExponential(2) : v.toFixed(2)),
    })));
    const opts = {
      width: Math.max(box.clientWidth - 8, 240), height: 210, series,
      scales: { x: { time: false }, y: log ? { distr: 3 } : {} },
      axes: [{ label: "DSSPA round" }, { label: title, size: 64,
        values: (u, vals) => vals.map(v => (v === null ? "" : log ? v.toExponential(0) : v.toLocaleString("en")) ) }],
      legend: { live: true },
      cursor: { drag: { x: true, y: false } },
    };
    return new uPlot(opts, this.data(log ? 4 : 3), box);
  },

  offline() {
    for (const id of ["chart-cost", "chart-dis"]) {
      const box = document.getElementById(id);
      if (!box.childElementCount) box.textContent = "no consensus offline: a plan file carries none (watch a formation live)";
    }
  },

  render() {
    if (!this.dirty) return;
    this.dirty = false;
    const nodes = [...new Set(this.rows.map(r => r[0]))].sort((a, b) => a - b);
    if (nodes.join() !== this.nodes.join()) {
      this.nodes = nodes;
      this.plots.cost = this.make("chart-cost", "global cost [m]", false);
      this.plots.dis = this.make("chart-dis", "disagreement (relative)", true);
      return;
    }
    this.plots.cost.setData(this.data(3));
    this.plots.dis.setData(this.data(4));
  },
};
