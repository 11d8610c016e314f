"""The preview's web side without a browser: the page's data (view, ellipse, downloads),
the shared state (bounded, lost nodes, wrong types), and the server (routes, event
stream, garbage, limits, loopback only)."""

from __future__ import annotations

import asyncio
import json
import math
import socket
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from planner.apps import geometry as geo
from planner.apps import preview
from planner.apps.web import export, server, state
from planner.apps.web.server import PreviewServer, parse_address
from planner.apps.web.state import LiveState, clean_status, display_status
from planner.apps.web.view import formation_view
from planner.cli import main
from planner.core.frames import geodetic_to_enu
from planner.errors import ScenarioError
from planner.plan.read import load_plan
from planner.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "sitl_configs" / "scenarios"


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    out = tmp_path_factory.mktemp("web") / "plan.json"
    assert main(["plan", str(SCENARIOS / "altitude-exp1.toml"), "--quiet", "--json", str(out)]) == 0
    return load_plan(out), load_scenario(SCENARIOS / "altitude-exp1.toml")


def test_the_error_ellipse_is_the_crlb_of_the_plans_gdop(planned):
    plan, _ = planned
    ell = geo.error_ellipse(plan)
    p = geo.covariance(plan)
    assert ell is not None and p is not None
    # sqrt(trace F⁻¹) is the network GDOP; the ellipse is the horizontal block of F⁻¹
    assert ell.rms_3d_m == pytest.approx(plan.gdop_m, rel=1e-9)
    assert ell.semi_major_m**2 + ell.semi_minor_m**2 + p[2, 2] == pytest.approx(plan.gdop_m**2)
    pts = ell.points_en(np.zeros(2))
    r = np.linalg.norm(pts, axis=1)
    assert r.max() == pytest.approx(ell.semi_major_m, rel=1e-3)
    assert r.min() == pytest.approx(ell.semi_minor_m, rel=1e-2)


def test_transit_paths_climb_before_crossing(planned):
    plan, scenario = planned
    paths = geo.transit_paths(plan, {u.id: u.initial_enu_m for u in scenario.uavs})
    for u in plan.uavs:
        start, turn, slot = paths[u.id]
        np.testing.assert_allclose(start, scenario.uav(u.id).initial_enu_m)
        np.testing.assert_allclose(turn[:2], start[:2])  # up or down first, on the spot
        assert turn[2] == pytest.approx(slot[2])  # then across at the layer's height
        np.testing.assert_allclose(slot, u.enu_m)


def test_the_view_places_every_uav_and_its_layer(planned):
    plan, scenario = planned
    view = formation_view(plan, scenario)
    assert [u["id"] for u in view["uavs"]] == list(plan.uav_ids)
    for u, slot in zip(view["uavs"], plan.uavs, strict=True):
        enu = geodetic_to_enu(
            u["slot"]["lat"], u["slot"]["lon"], u["slot"]["alt_amsl_m"], plan.origin
        )
        np.testing.assert_allclose(enu, slot.enu_m, atol=1e-3)
        assert u["height_m"] == pytest.approx(slot.enu_m[2])
    for q in view["layers"]:
        assert q["alt_amsl_m"] == pytest.approx(plan.origin.alt_m + q["height_m"])
        ring = np.array(q["ring"])
        assert ring.shape[1] == 2 and len(ring) > 50
    assert view["gdop_m"] == plan.gdop_m and view["side_axis_label"] == "East of the target"


def test_the_downloads_are_a_qgc_plan_per_vehicle_kml_and_geojson(planned):
    plan, scenario = planned
    view = formation_view(plan, scenario)
    files = export.downloads(plan, view, preview.qgc_documents(scenario, plan)).files
    assert {f"uav{i}.plan" for i in plan.uav_ids} | {
        "plan.json",
        "formation.kml",
        "formation.geojson",
    } == set(files)
    gj = json.loads(files["formation.geojson"][1])
    kinds = [f["properties"]["kind"] for f in gj["features"]]
    assert kinds.count("slot") == len(plan.uavs) and kinds.count("transit") == len(plan.uavs)
    assert "error ellipse" in kinds and "target" in kinds
    kml = ET.fromstring(files["formation.kml"][1])
    marks = kml.findall(".//{http://www.opengis.net/kml/2.2}Placemark")
    assert len(marks) == len(gj["features"])
    qgc = json.loads(files["uav2.plan"][1])
    slot = [plan.uav(2).lat_deg, plan.uav(2).lon_deg]
    assert qgc["mission"]["items"][-1]["params"][4:6] == pytest.approx(slot, abs=1e-7)  # 1e-7°
    assert json.loads(files["plan.json"][1]) == plan.to_json()


def test_display_status_lost_on_station_and_flying():
    assert (
        display_status("planning", 0.1, distance_to_slot_m=None, height_above_home_m=None)
        == "planning"
    )
    assert (
        display_status("starting", 0.1, distance_to_slot_m=None, height_above_home_m=None)
        == "joining"
    )
    assert (
        display_status(
            "verified", state.LOST_AFTER_S + 1, distance_to_slot_m=1.0, height_above_home_m=50.0
        )
        == "lost"
    )
    assert (
        display_status("verified", 0.1, distance_to_slot_m=3.0, height_above_home_m=50.0)
        == "on station"
    )
    assert (
        display_status("verified", 0.1, distance_to_slot_m=900.0, height_above_home_m=50.0)
        == "flying"
    )
    assert (
        display_status("verified", 0.1, distance_to_slot_m=900.0, height_above_home_m=0.0)
        == "verified"
    )
    assert set(state.STATUSES) >= {
        "joining",
        "planning",
        "committed",
        "uploading",
        "verified",
        "flying",
        "on station",
        "lost",
    }


def test_the_state_is_bounded_and_takes_no_wrong_types(monkeypatch):
    now = [0.0]
    st = LiveState(mission="m", members=(1, 2), clock=lambda: now[0])
    monkeypatch.setattr(state, "HISTORY_ROWS", 100)
    for r in range(1000):
        st.update_status(1, {"phase": "planning", "round": r, "disagreement": 1.0 / (r + 1)})
    msg, since, _ = st.update(0, -1)
    assert len(st._rows) <= 100 and since == 1000 and msg["history"][-1][1] == 999
    st.update_status(2, {"phase": ["x"], "round": "7", "local_cost": float("nan"), "members": 3})
    row = next(n for n in st.nodes() if n["id"] == 2)
    assert row["phase"] == "?" and row["round"] == -1 and row["local_cost"] is None
    assert clean_status({"error": "x" * 10_000})["error"] == "x" * 200
    monkeypatch.setattr(state, "MAX_NODES", 3)
    for uid in range(100):
        st.update_status(uid, {"phase": "planning"})
    assert len(st._nodes) == 3
    now[0] = 100.0
    assert {n["status"] for n in st.nodes() if n["seen"]} == {"lost"}


def test_parse_address_is_loopback_unless_told():
    assert parse_address("127.0.0.1:8080") == ("127.0.0.1", 8080)
    assert parse_address("9000") == ("127.0.0.1", 9000)
    with pytest.raises(ScenarioError, match="allow-non-loopback"):
        parse_address("0.0.0.0:8080")
    assert parse_address("0.0.0.0:8080", allow_non_loopback=True) == ("0.0.0.0", 8080)
    with pytest.raises(ScenarioError, match="HOST:PORT"):
        parse_address("example.org:80")


def _req(path: str) -> bytes:
    return f"GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n".encode()


async def _get(port: int, request: bytes, until: bytes = b"", limit: int = 1 << 20) -> bytes:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.write(request)
    await writer.drain()
    data = b""
    try:
        while len(data) < limit:
            chunk = await asyncio.wait_for(reader.read(65536), 10.0)
            if not chunk:
                break
            data += chunk
            if until and until in data:
                break
    finally:
        writer.close()
    return data


def _serve(planned_pair, body):
    plan, scenario = planned_pair

    async def run():
        st = LiveState(mission=plan.mission, members=plan.uav_ids)
        srv = PreviewServer(st)
        url = await srv.start("127.0.0.1", 0)
        port = int(url.rsplit(":", 1)[1].strip("/"))
        try:
            return await body(st, srv, port, plan, scenario)
        finally:
            await srv.stop()

    return asyncio.run(run())


def test_the_server_serves_the_page_and_pushes_the_plan(planned):
    async def body(st, srv, port, plan, scenario):
        page = await _get(port, _req("/"))
        assert b"200 OK" in page and b"leaflet.js" in page
        js = await _get(
            port,
            _req("/static/vendor/leaflet/leaflet.js"),
        )
        assert b"200 OK" in js and len(js) > 100_000
        none = await _get(port, _req("/download/plan.json"))
        assert b"404" in none.split(b"\r\n")[0]
        from planner.apps.web.live import publish_plan

        publish_plan(st, plan, scenario, preview.qgc_documents(scenario, plan))
        stream = await _get(
            port, b"GET /api/events HTTP/1.1\r\nHost: x\r\n\r\n", until=b"\n\n", limit=1 << 22
        )
        assert b"text/event-stream" in stream
        event = json.loads(stream.split(b"data: ", 1)[1].split(b"\n\n", 1)[0])
        assert event["plan"]["gdop_m"] == plan.gdop_m and len(event["nodes"]) == len(plan.uavs)
        got = await _get(port, _req("/download/uav1.plan"))
        assert b"attachment" in got and b'"fileType": "Plan"' in got
        return True

    assert _serve(planned, body)


def test_the_server_survives_garbage_and_limits_streams(planned, monkeypatch):
    monkeypatch.setattr(server, "MAX_STREAMS", 2)

    async def body(st, srv, port, plan, scenario):
        for junk in (
            b"\x00\xff" * 500 + b"\r\n\r\n",
            b"GET /" + b"a" * 70_000 + b" HTTP/1.1\r\n\r\n",
            b"POST /api/state HTTP/1.1\r\nContent-Length: 99999999\r\n\r\n" + b"x" * 4096,
            _req("/static/../../etc/passwd"),
            _req("/download/..%2F..%2Fetc"),
        ):
            reply = await _get(port, junk)
            assert not reply or reply.split(b" ", 2)[1][:1] == b"4", reply[:200]
        streams = [await asyncio.open_connection("127.0.0.1", port) for _ in range(2)]
        for _, w in streams:
            w.write(b"GET /api/events HTTP/1.1\r\nHost: x\r\n\r\n")
            await w.drain()
        for r, _ in streams:
            await asyncio.wait_for(r.readuntil(b"\n\n"), 10.0)
        third = await _get(port, _req("/api/events"))
        assert b"503" in third.split(b"\r\n")[0]
        for _, w in streams:
            w.close()
        ok = await _get(port, _req("/api/state"))
        assert b"200 OK" in ok  # still serving
        return True

    assert _serve(planned, body)


def test_serve_refuses_a_busy_port_in_one_line(planned, tmp_path, capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        plan = tmp_path / "p.json"
        plan.write_text(json.dumps(planned[0].to_json()))
        code = main(["preview", "--plan", str(plan), "--serve", f"127.0.0.1:{port}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "cannot listen on" in err[0]
    assert math.isfinite(planned[0].gdop_m)


def test_every_file_of_the_page_is_package_data():
    """pip install (editable or not) ships the page: pyproject's patterns cover every
    file under static/, the licences of the shipped libraries among them."""
    import fnmatch
    import tomllib

    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"][
        "setuptools"
    ]["package-data"]["planner.apps.web"]
    static = server.static_dir()
    files = [p.relative_to(static.parent).as_posix() for p in static.rglob("*") if p.is_file()]
    assert {"static/vendor/leaflet/LICENSE", "static/vendor/uplot/LICENSE"} <= set(files)

    def covers(pattern: str, name: str) -> bool:  # setuptools' glob: "*" stops at "/"
        a, b = pattern.split("/"), name.split("/")
        return len(a) == len(b) and all(
            fnmatch.fnmatchcase(y, x) for x, y in zip(a, b, strict=True)
        )

    missing = [f for f in files if not any(covers(pat, f) for pat in patterns)]
    assert not missing, missing
