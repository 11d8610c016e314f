"""Attacks over the real transport: ``parallax node`` processes on loopback Zenoh with a
mission key, and an outsider peer without it (``attacker.py``). What depends on the
transport is shown here: 1 MiB messages dropped inside Zenoh (at its reassembly cap,
shared memory being off: never handed to the process), messages just over the wire's cap
and deep JSON dropped before any parsing, a liveliness token that does not keep a killed
member in. The figures (RSS, commit time
against the clean run): ``benchmarks/attacks.py``."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest
from attacker import Outsider
from nodeharness import SCENARIOS, NodeFormation

from links.mesh.wire import MAX_MESSAGE_BYTES

pytestmark = pytest.mark.slow

KEY_HEX = "7e" * 32
DONE = ("committed", "stopped")


def _started(form: NodeFormation) -> bool:
    """Every node heard planning, none committed, one past round 3: the attack lands
    mid-run (statuses come once a second, so not every node need be seen past 3)."""
    ids = form.scenario.uav_ids

    def planning(o) -> bool:
        st = [o.statuses.get(i) for i in ids]
        if any(s is None or s.get("committed") or s.get("round", -1) < 1 for s in st):
            return False
        return max(s.get("round", -1) for s in st) >= 3

    return form.wait(planning, 120.0)


def _outsider(form: NodeFormation) -> Outsider:
    endpoints = [f"tcp/127.0.0.1:{p}" for p in form.ports.values()]
    return Outsider(form.scenario.name, form.scenario.uav_ids, endpoints)


def test_floods_of_huge_and_deep_messages_change_nothing(tmp_path):
    path = SCENARIOS / "altitude-exp1.toml"
    extra = ["--round-period", "0.3"]  # the run lasts seconds: the attack lands mid-run
    with NodeFormation(path, tmp_path, key_hex=KEY_HEX, extra=extra) as form:
        assert _started(form), form.logs()
        bad = _outsider(form)
        try:
            bad.flood_oversized(1.0)  # 1 MiB: Zenoh drops it, nothing to count
            bad.flood_oversized(1.0, size=2 * MAX_MESSAGE_BYTES)  # counted as oversized
            bad.deep(300)
            bad.wrong_version(50)
        finally:
            bad.close()
        assert form.wait(lambda o: form.all_phase(DONE), 240.0), form.logs()
        reasons = ("oversized", "forged", "garbage", "wrong_version")

        def counted(o) -> bool:  # every node has named every kind of reject
            return all(
                all(o.statuses[i]["rejected"].get(r, 0) > 0 for r in reasons)
                for i in form.scenario.uav_ids
            )

        assert form.wait(counted, 60.0), {
            i: s["rejected"] for i, s in form.observer.statuses.items()
        }
        plans = {uid: form.plan(uid) for uid in form.scenario.uav_ids}
    out = tmp_path / "clean.json"
    cmd = [sys.executable, "-m", "planner.cli", "plan", str(path), "--quiet", "--json", str(out)]
    subprocess.run(cmd, check=True, timeout=300)
    clean = json.loads(out.read_text(encoding="utf-8"))
    assert all(p["x"] == clean["x"] for p in plans.values())
    assert all(code == 0 for code in form.exit_codes.values()), form.exit_codes
    logs = form.logs()
    assert "Traceback" not in logs and logs.count("refused since the last summary") < 60


def test_a_fake_token_does_not_keep_a_killed_process_in(tmp_path):
    path = SCENARIOS / "paper-exp1.toml"
    victim = 5
    extra = ["--peer-timeout", "1.5", "--round-period", "0.5"]
    with NodeFormation(path, tmp_path, key_hex=KEY_HEX, extra=extra) as form:
        assert _started(form), form.logs()
        bad = _outsider(form)
        try:
            os.kill(form.procs[victim].pid, signal.SIGKILL)
            bad.fake_token(victim)  # as good as at once: the token never looks gone long
            form.exit_codes[victim] = form.procs[victim].stop(5.0)
            survivors = sorted(i for i in form.scenario.uav_ids if i != victim)
            assert form.wait(lambda o: form.all_phase(DONE, survivors), 180.0), form.logs()
        finally:
            bad.close()
        plans = {uid: form.plan(uid) for uid in survivors}
    assert len({json.dumps(p["x"]) for p in plans.values()}) == 1
    assert all(p["members"] == survivors and p["epoch"] == 1 for p in plans.values())
    assert all(form.exit_codes[i] == 0 for i in survivors), form.exit_codes
