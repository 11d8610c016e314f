/* Shared by the page's scripts: status and layer colours, numbers, nice steps. */
"use strict";
const STATUS_COLOURS = {
  "joining": "#8d99a6", "planning": "#1e88e5", "committed": "#8e24aa", "uploading": "#f57c00",
  "verified": "#43a047", "flying": "#00acc1", "on station": "#1b5e20", "lost": "#e53935",
  "failed": "#8b0000", "stopped": "#5f6b77", "planned": "#546e7a",
};
const LAYER_COLOURS = ["#1565c0", "#ef6c00", "#2e7d32", "#6a1b9a", "#c62828", "#00838f"];
function layerColour(q) { return LAYER_COLOURS[q % LAYER_COLOURS.length]; }
function nodeColour(k, n) { return `hsl(${Math.round(360 * k / Math.max(n, 1))}, 70%, 42%)`; }
function fmt(v, digits) {
  if (v === null || v === undefined || !Number.isFinite(v)) return "–";
  return v.toFixed(digits);
}
function fmtSci(v) {
  if (v === null || v === undefined || !Number.isFinite(v)) return "–";
  return v.toExponential(1);
}
function niceStep(span, parts) {
  const raw = span / parts;
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}
function metres(v) { return Math.abs(v) >= 1000 ? `${(v / 1000).toFixed(v % 1000 ? 1 : 0)} km` : `${v} m`; }
function el(tag, attrs, text) {
  const e = document.createElementNS("http://www.w3.org/2000/svg", tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}
