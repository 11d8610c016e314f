/* The page: one event stream from the preview's server; every update redraws the
   table, the markers and, when it changed, the plan. */
"use strict";
const App = {
  plan: null, frame: null, started: false, nodes: [],

  start() {
    const source = new EventSource("/api/events");
    const link = document.getElementById("link");
    source.onopen = () => { link.textContent = "connected: updates pushed by the preview"; link.className = "link live"; };
    source.onerror = () => { link.textContent = "connection lost, retrying…"; link.className = "link"; };
    source.onmessage = (e) => this.update(JSON.parse(e.data));
    setInterval(() => Charts.render(), 500);
  },

  update(msg) {
    if (!this.started) {
      this.started = true;
      this.frame = msg.frame || null;
      const c = (this.frame && this.frame.target) || { lat: 0, lon: 0 };
      FormationMap.init(msg.config || {}, [c.lat, c.lon]);
      FormationMap.drawFrame(this.frame);
      this.legend(msg.statuses);
    }
    document.getElementById("mission").textContent = msg.mission || "parallax preview";
    document.getElementById("source").textContent = msg.source === "live"
      ? "live from the Zenoh mesh" : `offline, ${msg.note || "from a plan file"}`;
    if ("plan" in msg && msg.plan) this.setPlan(msg.plan, msg.downloads || []);
    this.nodes = msg.nodes;
    this.table(msg.nodes);
    FormationMap.drawUavs(msg.nodes, this.plan, this.frame);
    FormationMap.drawEmitter(msg.emitter || null);
    const ef = document.getElementById("emitter-figure");
    if (ef) ef.textContent = msg.emitter
      ? `emitter estimate ±${fmt(msg.emitter.sqrt_trace_m, 1)} m (√trace)` : "";
    Charts.add(msg.history || []);
    if (msg.source !== "live") Charts.offline();
  },

  setPlan(plan, downloads) {
    this.plan = plan;
    const g = document.getElementById("gdop"), b = document.getElementById("gdop-bound");
    g.dataset.value = plan.gdop_m === null ? "" : String(plan.gdop_m);
    b.dataset.value = plan.gdop_bound_m === null ? "" : String(plan.gdop_bound_m);
    g.textContent = plan.gdop_m === null ? "–" : `${fmt(plan.gdop_m, 3)} m`;
    b.textContent = plan.gdop_bound_m === null ? "–" : `${fmt(plan.gdop_bound_m, 3)} m`;
    const ell = plan.ellipse;
    document.getElementById("ellipse-figure").textContent = ell
      ? `error ellipse (1 σ) ${fmt(ell.semi_major_m, 1)} × ${fmt(ell.semi_minor_m, 1)} m` : "";
    const d = document.getElementById("downloads");
    d.replaceChildren();
    for (const name of downloads) {
      const a = document.createElement("a");
      a.href = `/download/${encodeURIComponent(name)}`; a.textContent = name; a.download = name;
      d.append(a);
    }
    FormationMap.drawPlan(plan);
    SideView.draw(plan);
  },

  legend(statuses) {
    const box = document.getElementById("legend");
    box.replaceChildren();
    for (const s of statuses) {
      const item = document.createElement("span");
      item.innerHTML = `<i style="background:${STATUS_COLOURS[s]}"></i>`;
      item.append(s);
      box.append(item);
    }
  },

  table(nodes) {
    const layers = {};
    for (const u of (this.plan && this.plan.uavs) || []) layers[u.id] = u.layer;
    const body = document.querySelector("#uav-table tbody");
    const rows = nodes.map(n => {
      const tr = document.createElement("tr");
      tr.dataset.uav = n.id; tr.dataset.status = n.status;
      const cells = [n.id, layers[n.id] ?? "–", null, n.round >= 0 ? n.round : "–",
        fmt(n.global_cost, 2), fmtSci(n.disagreement)];
      cells.forEach((c, i) => {
        const td = document.createElement("td");
        if (i === 2) {
          td.className = "status";
          const s = document.createElement("span");
          s.style.background = STATUS_COLOURS[n.status] || "#444";
          s.textContent = n.status; td.append(s);
          if (n.error) td.title = n.error;
        } else td.textContent = c;
        tr.append(td);
      });
      return tr;
    });
    body.replaceChildren(...rows);
    const count = {};
    for (const n of nodes) count[n.status] = (count[n.status] || 0) + 1;
    document.getElementById("counts").textContent =
      Object.entries(count).map(([k, v]) => `${v} ${k}`).join(" · ");
  },
};
App.start();
