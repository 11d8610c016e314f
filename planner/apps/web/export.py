"""The plan's downloads: one QGroundControl ``.plan`` per vehicle, the formation as
GeoJSON and KML (target, error ellipse, rings, slots, transit paths), the plan JSON."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any
from xml.etree import ElementTree as ET

from planner.apps.web.state import Downloads
from planner.plan.document import Plan

GEOJSON = "application/geo+json"
KML = "application/vnd.google-earth.kml+xml"
JSON = "application/json"


def _feature(geometry: dict[str, Any], **properties: Any) -> dict[str, Any]:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _line(points: list[dict[str, float]]) -> dict[str, Any]:
    return {
        "type": "LineString",
        "coordinates": [[p["lon"], p["lat"], p["alt_amsl_m"]] for p in points],
    }


def geojson(view: Mapping[str, Any]) -> dict[str, Any]:
    """The formation as a GeoJSON FeatureCollection (lon, lat, metres AMSL; RFC 7946)."""
    feats = []
    t = view.get("target")
    if t is not None:
        feats.append(
            _feature(
                {"type": "Point", "coordinates": [t["lon"], t["lat"], t["alt_amsl_m"]]},
                kind="target",
                name="target",
            )
        )
    ell = view.get("ellipse")
    if ell is not None:
        ring = [[lon, lat] for lat, lon in ell["points"]]
        feats.append(
            _feature(
                {"type": "Polygon", "coordinates": [ring]},
                kind="error ellipse",
                name="1-σ error ellipse of the target estimate",
                semi_major_m=ell["semi_major_m"],
                semi_minor_m=ell["semi_minor_m"],
            )
        )
    for q in view.get("layers", []):
        if q["ring"] and q["alt_amsl_m"] is not None:
            coords = [[lon, lat, q["alt_amsl_m"]] for lat, lon in q["ring"]]
            feats.append(
                _feature(
                    {"type": "LineString", "coordinates": coords},
                    kind="ring",
                    name=f"layer {q['index']} ring",
                    layer=q["index"],
                    rho_m=q["rho_m"],
                )
            )
    for u in view.get("uavs", []):
        s = u["slot"]
        feats.append(
            _feature(
                {"type": "Point", "coordinates": [s["lon"], s["lat"], s["alt_amsl_m"]]},
                kind="slot",
                name=f"UAV {u['id']}",
                uav=u["id"],
                layer=u["layer"],
                alt_amsl_m=s["alt_amsl_m"],
            )
        )
        if u["transit"]:
            feats.append(
                _feature(
                    _line(u["transit"]), kind="transit", name=f"UAV {u['id']} transit", uav=u["id"]
                )
            )
    return {
        "type": "FeatureCollection",
        "name": view.get("mission") or "formation",
        "features": feats,
    }


def _coords(points: list[list[float]] | list[tuple[float, float, float]]) -> str:
    return " ".join(f"{lon:.8f},{lat:.8f},{alt:.2f}" for lon, lat, alt in points)


def _placemark(doc: ET.Element, name: str, geometry: str, coords: str, *, absolute: bool) -> None:
    pm = ET.SubElement(doc, "Placemark")
    ET.SubElement(pm, "name").text = name
    geom = ET.SubElement(pm, geometry)
    if absolute:
        ET.SubElement(geom, "altitudeMode").text = "absolute"
    target = geom
    if geometry == "Polygon":
        target = ET.SubElement(ET.SubElement(geom, "outerBoundaryIs"), "LinearRing")
    ET.SubElement(target, "coordinates").text = coords


def kml(view: Mapping[str, Any]) -> bytes:
    """The same features as :func:`geojson` as a KML 2.2 document (altitudes absolute, AMSL)."""
    root = ET.Element("kml", xmlns="http://www.opengis.net/kml/2.2")
    doc = ET.SubElement(root, "Document")
    ET.SubElement(doc, "name").text = str(view.get("mission") or "formation")
    for f in geojson(view)["features"]:
        g, p = f["geometry"], f["properties"]
        if g["type"] == "Point":
            _placemark(doc, p["name"], "Point", _coords([g["coordinates"]]), absolute=True)
        elif g["type"] == "LineString":
            _placemark(doc, p["name"], "LineString", _coords(g["coordinates"]), absolute=True)
        else:
            ring = [(lon, lat, 0.0) for lon, lat in g["coordinates"][0]]
            _placemark(doc, p["name"], "Polygon", _coords(ring), absolute=False)
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def downloads(plan: Plan, view: Mapping[str, Any], qgc: Mapping[int, dict[str, Any]]) -> Downloads:
    """Every download of a plan: ``qgc`` holds each vehicle's QGC document by UAV id."""
    files = {
        "plan.json": (JSON, (json.dumps(plan.to_json(), indent=2) + "\n").encode()),
        "formation.geojson": (GEOJSON, json.dumps(geojson(view), indent=1).encode()),
        "formation.kml": (KML, kml(view)),
    }
    for uid, doc in qgc.items():
        files[f"uav{uid}.plan"] = (
            JSON,
            (json.dumps(doc, indent=4, allow_nan=False) + "\n").encode(),
        )
    return Downloads(files)
