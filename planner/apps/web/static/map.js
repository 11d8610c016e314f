/* The map: Leaflet with the operator's tiles or a metric grid and a scale bar; the
   target, its error ellipse, rings, slots, bearing lines, transit paths and one marker
   per UAV coloured by status. */
"use strict";
const FormationMap = {
  map: null, planLayer: null, gridLayer: null, markers: {}, fitted: false,

  init(config, centre) {
    this.map = L.map("map", { zoomSnap: 0.25, preferCanvas: false }).setView(centre, 12);
    if (config && config.tiles) {
      L.tileLayer(config.tiles, { maxZoom: 22, attribution: config.attribution || "" }).addTo(this.map);
    } else {
      this.gridLayer = L.layerGroup().addTo(this.map);
      this.map.on("moveend zoomend", () => this.drawGrid());
    }
    L.control.scale({ metric: true, imperial: false, maxWidth: 160 }).addTo(this.map);
    this.planLayer = L.layerGroup().addTo(this.map);
    this.drawGrid();
  },

  drawGrid() {
    if (!this.gridLayer) return;
    this.gridLayer.clearLayers();
    const b = this.map.getBounds(), c = b.getCenter();
    const mLat = 111320, mLon = 111320 * Math.cos(c.lat * Math.PI / 180);
    const widthM = (b.getEast() - b.getWest()) * mLon;
    const step = niceStep(widthM, 8);
    const style = { color: "#b8c2cc", weight: 1, interactive: false };
    const e0 = Math.floor(b.getWest() * mLon / step) * step, e1 = b.getEast() * mLon;
    for (let e = e0; e <= e1; e += step) {
      this.gridLayer.addLayer(L.polyline([[b.getSouth(), e / mLon], [b.getNorth(), e / mLon]], style));
    }
    const n0 = Math.floor(b.getSouth() * mLat / step) * step, n1 = b.getNorth() * mLat;
    for (let n = n0; n <= n1; n += step) {
      this.gridLayer.addLayer(L.polyline([[n / mLat, b.getWest()], [n / mLat, b.getEast()]], style));
    }
    document.getElementById("grid-label").textContent = `no map tiles: grid ${metres(step)}`;
  },

  drawFrame(frame) {
    if (!frame || !frame.target || this.planDrawn) return;
    this.planLayer.clearLayers();
    this.target(frame.target);
    for (const s of frame.starts || []) this.start(s);
    this.fit(this.planLayer);
  },

  target(t) {
    L.marker([t.lat, t.lon], {
      icon: L.divIcon({ className: "target-marker", html: "✛", iconSize: [22, 22] }),
      title: `target estimate, ${fmt(t.alt_amsl_m, 0)} m AMSL`,
    }).addTo(this.planLayer);
  },

  start(s) {
    L.marker([s.lat, s.lon], {
      icon: L.divIcon({ className: "start-marker", iconSize: [8, 8] }),
      title: `UAV ${s.id} start, ${fmt(s.alt_amsl_m, 0)} m AMSL`,
    }).addTo(this.planLayer);
  },

  drawEmitter(em) {
    // the closed loop's estimate of the emitter and its 1-σ ellipse, redrawn as it shrinks
    if (!this.emitterLayer) this.emitterLayer = L.layerGroup().addTo(this.map);
    this.emitterLayer.clearLayers();
    if (!em) return;
    L.polygon(em.points, { color: "#6a1b9a", weight: 2, fillOpacity: 0.15,
      className: "emitter-ellipse" })
      .bindTooltip(`emitter estimate (UAV ${em.from}): 1-σ ${fmt(em.semi_major_m, 1)} × ` +
        `${fmt(em.semi_minor_m, 1)} m, √trace ${fmt(em.sqrt_trace_m, 1)} m`)
      .addTo(this.emitterLayer);
    L.marker([em.lat, em.lon], {
      icon: L.divIcon({ className: "emitter-marker", html: "◉", iconSize: [18, 18] }),
      title: `emitter estimate, ${fmt(em.alt_amsl_m, 0)} m AMSL`,
    }).addTo(this.emitterLayer);
  },

  drawPlan(plan) {
    this.planDrawn = true;
    this.planLayer.clearLayers();
    const t = plan.target;
    if (plan.ellipse) {
      L.polygon(plan.ellipse.points, { color: "#c62828", weight: 2, dashArray: "6 4",
        fillOpacity: 0.08, className: "error-ellipse" })
        .bindTooltip(`1-σ error ellipse of the target estimate: ${fmt(plan.ellipse.semi_major_m, 1)} × ` +
          `${fmt(plan.ellipse.semi_minor_m, 1)} m (East–North)`).addTo(this.planLayer);
    }
    for (const q of plan.layers) {
      if (q.ring.length) {
        L.polyline(q.ring, { color: layerColour(q.index), weight: 1.5, opacity: 0.8 })
          .bindTooltip(`layer ${q.index} ring, ρ = ${fmt(q.rho_m, 1)} m, ` +
            `${fmt(q.alt_amsl_m, 0)} m AMSL (${fmt(q.height_m, 0)} m above the origin)`)
          .addTo(this.planLayer);
      }
    }
    for (const u of plan.uavs) {
      const colour = layerColour(u.layer);
      if (t) {
        L.polyline([[u.slot.lat, u.slot.lon], [t.lat, t.lon]],
          { color: colour, weight: 1, opacity: 0.55, dashArray: "2 4", className: "bearing-line",
            interactive: false }).addTo(this.planLayer);
      }
      if (u.transit.length) {
        L.polyline(u.transit.map(p => [p.lat, p.lon]),
          { color: "#5d6b7a", weight: 1.5, dashArray: "5 5", className: "transit-path" })
          .bindTooltip(`UAV ${u.id} transit: to layer ${u.layer} ` +
            `(${fmt(u.slot.alt_amsl_m, 0)} m AMSL), then to its slot`).addTo(this.planLayer);
        this.start({ id: u.id, ...u.start });
      }
      L.circleMarker([u.slot.lat, u.slot.lon], { radius: 7, color: colour, weight: 2,
        fillOpacity: 0.15, className: "slot-marker" })
        .bindTooltip(`UAV ${u.id} slot · layer ${u.layer} · ${fmt(u.slot.alt_amsl_m, 1)} m AMSL`)
        .addTo(this.planLayer);
    }
    if (t) this.target(t);
    this.fit(this.planLayer, true);
  },

  fit(layer, force) {
    if (this.fitted && !force) return;
    const b = L.featureGroup(layer.getLayers()).getBounds();
    if (b.isValid()) { this.map.fitBounds(b.pad(0.08)); this.fitted = true; }
  },

  drawUavs(nodes, plan, frame) {
    const slots = {}, starts = {};
    for (const u of (plan && plan.uavs) || []) { slots[u.id] = u.slot; if (u.start) starts[u.id] = u.start; }
    for (const s of (frame && frame.starts) || []) if (!starts[s.id]) starts[s.id] = s;
    for (const n of nodes) {
      const where = n.position || starts[n.id] || slots[n.id];
      if (!where) continue;
      const colour = STATUS_COLOURS[n.status] || "#444";
      const html = `<div class="uav-marker" data-uav="${n.id}" data-status="${n.status}" ` +
        `style="background:${colour}">${n.id}</div>`;
      let m = this.markers[n.id];
      if (!m) {
        m = this.markers[n.id] = L.marker([where.lat, where.lon], { zIndexOffset: 1000 }).addTo(this.map);
      }
      m.setLatLng([where.lat, where.lon]);
      if (m._html !== html) {
        m.setIcon(L.divIcon({ className: "", html, iconSize: [22, 22], iconAnchor: [11, 11] }));
        m._html = html;
        m.bindTooltip(`UAV ${n.id}: ${n.status}` + (n.position ? " (vehicle position)" : " (planned start)"));
      }
    }
  },
};
