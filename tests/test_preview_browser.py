"""The preview's web page in a real browser: headless Chromium (Debian's chromium and
chromium-driver, driven by selenium) against a running formation and against a plan file.

Skipped, saying why, where the browser, its driver or selenium is missing (`.ci/run`
installs them). Screenshots go to ``$PARALLAX_SCREENSHOT_DIR`` when set (docs/figures/
holds the ones docs/preview.md shows), else to the test's temporary folder.
"""

from __future__ import annotations

import json
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "sitl_configs" / "scenarios"
CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--window-size=1500,1150",
)

pytestmark = pytest.mark.slow


def _need_browser() -> Any:
    for path in (CHROMIUM, CHROMEDRIVER):
        if not path.exists():
            pytest.skip(f"{path} is not installed (apt-get install chromium chromium-driver)")
    return pytest.importorskip(
        "selenium.webdriver", reason="selenium is not installed (pip install -e .[dev])"
    )


@pytest.fixture
def browser() -> Iterator[Any]:
    webdriver = _need_browser()
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    for flag in FLAGS:
        options.add_argument(flag)
    profile = tempfile.mkdtemp(prefix="parallax-chromium-")
    options.add_argument(f"--user-data-dir={profile}")
    options.binary_location = str(CHROMIUM)
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    try:
        yield driver
    finally:
        driver.quit()  # ends the chromedriver and the browser it started, by their PIDs
        shutil.rmtree(profile, ignore_errors=True)


def _screenshot_dir(tmp_path: Path) -> Path:
    where = os.environ.get("PARALLAX_SCREENSHOT_DIR")
    return Path(where) if where else tmp_path


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "planner.cli", *args]


class Lines:
    """A child's stderr read by a thread, so that waiting for a line has a deadline."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.seen: list[str] = []
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.put(line)
        self.lines.put(None)

    def wait_for(self, pattern: str, timeout: float) -> re.Match[str] | None:
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                return None
            if line is None:
                return None
            self.seen.append(line)
            if m := re.search(pattern, line):
                return m
        return None

    def stop(self, timeout: float = 60.0) -> tuple[int, str]:
        """SIGINT (as Ctrl-C), then SIGKILL after ``timeout``; (exit code, stderr)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.thread.join(10.0)
        if self.proc.stderr is not None:
            self.proc.stderr.close()
        while not self.lines.empty():
            line = self.lines.get()
            if line is not None:
                self.seen.append(line)
        return self.proc.returncode, "".join(self.seen)


def _page(driver: Any) -> dict[str, Any]:
    """What the page shows: markers and table rows by UAV, the GDOP figures, downloads."""
    return driver.execute_script(
        """
        const m = [...document.querySelectorAll('.uav-marker')];
        const rows = [...document.querySelectorAll('#uav-table tbody tr')];
        return {
          markers: m.map(e => [Number(e.dataset.uav), e.dataset.status]),
          rows: rows.map(r => [Number(r.dataset.uav), r.querySelector('td.status').textContent]),
          gdop: [document.getElementById('gdop').textContent,
                 document.getElementById('gdop').dataset.value],
          bound: [document.getElementById('gdop-bound').textContent,
                  document.getElementById('gdop-bound').dataset.value],
          downloads: [...document.querySelectorAll('#downloads a')].map(a => a.textContent),
          slots: document.querySelectorAll('path.slot-marker').length,
          bearings: document.querySelectorAll('path.bearing-line').length,
          ellipse: document.querySelectorAll('path.error-ellipse').length,
          side: document.querySelectorAll('#side circle.side-slot').length,
        };"""
    )


def _wait(driver: Any, until: Any, timeout: float) -> dict[str, Any]:
    from selenium.webdriver.support.ui import WebDriverWait

    WebDriverWait(driver, timeout, poll_frequency=0.5).until(lambda d: until(_page(d)))
    return _page(driver)


def _check_plan_figures(page: dict[str, Any], plan: dict[str, Any]) -> None:
    assert float(page["gdop"][1]) == plan["gdop_m"]
    assert float(page["bound"][1]) == plan["gdop_bound_m"]
    assert page["gdop"][0] == f"{plan['gdop_m']:.3f} m"
    assert page["bound"][0] == f"{plan['gdop_bound_m']:.3f} m"


def _start(*args: str) -> Lines:
    proc = subprocess.Popen(
        _cli(*args), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=ROOT
    )
    return Lines(proc)


SERVING = r"serving the preview on (http://127\.0\.0\.1:\d+/)"


def _chart_rounds(browser, nodes: int, limit_s: float) -> dict[int, set[int]]:
    """The rounds in the page's charts per node, once every node's run from round 1 is
    there (the preview asks each node for its info every few seconds), or at the limit."""
    end = time.monotonic() + limit_s
    while True:
        seen: dict[int, set[int]] = {}
        for uid, t in browser.execute_script("return Charts.rows.map(r => [r[0], r[1]])"):
            seen.setdefault(uid, set()).add(t)
        full = len(seen) == nodes and all(r == set(range(1, max(r) + 1)) for r in seen.values())
        if full or time.monotonic() > end:
            return seen
        time.sleep(0.5)


def test_the_page_follows_a_running_formation_until_every_uav_is_verified(browser, tmp_path):
    scenario = str(SCENARIOS / "altitude-exp1.toml")
    workdir = tmp_path / "run"
    swarm = _start(
        "swarm", scenario, "--workdir", str(workdir), "--linger", "600", "--timeout", "300"
    )
    preview = None
    try:
        m = swarm.wait_for(r"Zenoh seed (tcp/127\.0\.0\.1:\d+)", 120.0)
        assert m is not None, "the demo printed no seed"
        out = str(tmp_path / "out")
        preview = _start(
            "preview",
            "--scenario",
            scenario,
            "--connect",
            m.group(1),
            "--serve",
            "127.0.0.1:0",
            "--out",
            out,
        )
        url = preview.wait_for(SERVING, 60.0)
        assert url is not None, "the preview printed no address"
        browser.get(url.group(1))
        page = _wait(
            browser,
            lambda p: (
                len(p["markers"]) == 6
                and {s for _, s in p["markers"]} == {"verified"}
                and p["gdop"][1] != ""
            ),
            300.0,
        )
        assert sorted(uid for uid, _ in page["markers"]) == [1, 2, 3, 4, 5, 6]  # one per UAV
        assert [s for _, s in page["rows"]] == ["verified"] * 6
        stored = json.loads((workdir / "state" / "altitude-exp1-uav1-plan.json").read_text())
        _check_plan_figures(page, stored)
        assert page["slots"] == 6 and page["bearings"] == 6 and page["ellipse"] == 1
        assert page["side"] == 6
        assert {f"uav{i}.plan" for i in range(1, 7)} <= set(page["downloads"])
        assert {"formation.kml", "formation.geojson", "plan.json"} <= set(page["downloads"])
        with urllib.request.urlopen(url.group(1) + "download/uav3.plan", timeout=10) as r:
            qgc = json.loads(r.read())
        assert qgc["fileType"] == "Plan" and len(qgc["mission"]["items"]) == 3
        # the consensus charts have every round of every node, also those before the
        # preview attached (the nodes' info answers carry them)
        seen = _chart_rounds(browser, 6, 30.0)
        assert sorted(seen) == [1, 2, 3, 4, 5, 6]
        for uid, rounds in seen.items():
            assert rounds == set(range(1, max(rounds) + 1)), (uid, sorted(rounds))
        browser.save_screenshot(str(_screenshot_dir(tmp_path) / "preview-page-live.png"))
    finally:
        if preview is not None:
            code, err = preview.stop()
            assert code == 0, err[-2000:]
        code, err = swarm.stop()
    assert code == 0, err[-3000:]


def test_the_page_works_offline_from_a_plan_file(browser, tmp_path):
    scenario = str(SCENARIOS / "altitude-exp3.toml")
    plan_path = tmp_path / "plan.json"
    subprocess.run(
        _cli("plan", scenario, "--quiet", "--json", str(plan_path)),
        check=True,
        capture_output=True,
        cwd=ROOT,
        timeout=300,
    )
    plan = json.loads(plan_path.read_text())
    preview = _start(
        "preview", "--scenario", scenario, "--plan", str(plan_path), "--serve", "127.0.0.1:0"
    )
    try:
        url = preview.wait_for(SERVING, 60.0)
        assert url is not None
        browser.get(url.group(1))
        page = _wait(browser, lambda p: len(p["markers"]) == 19 and p["gdop"][1] != "", 60.0)
        assert {s for _, s in page["markers"]} == {"planned"}
        _check_plan_figures(page, plan)
        assert page["slots"] == 19 and page["side"] == 19
        assert {f"uav{i}.plan" for i in range(1, 20)} <= set(page["downloads"])
        browser.save_screenshot(str(_screenshot_dir(tmp_path) / "preview-page-offline.png"))
    finally:
        code, err = preview.stop()
    assert code == 0, err
