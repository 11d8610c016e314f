"""Upload time to the mock vehicle over loopback, per mission and per item.

For each backend (pymavlink, mavsdk), transport (UDP, TCP) and mission size, uploads
the mission ``--repeat`` times to a fresh mock vehicle (PX4 persona, no faults) on
127.0.0.1 and prints the median upload time, the time per item, and the median
read-back time.

    .venv/bin/python benchmarks/upload.py [--sizes 3 50 200] [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

from links.mavlink.codec import dialect
from links.mavlink.items import MissionItem
from links.mavlink.mavsdk_backend import MavsdkVehicle
from links.mavlink.mock.config import MockConfig, Persona
from links.mavlink.mock.endpoint import MockVehicle
from links.mavlink.vehicle import PymavlinkVehicle

M = dialect


def mission(n: int) -> list[MissionItem]:
    return [
        MissionItem(
            i,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_CMD_NAV_WAYPOINT,
            current=int(i == 0),
            x=473977420 + 500 * i,
            y=85455940 - 300 * i,
            z=60.0 + i % 7,
        )
        for i in range(n)
    ]


def run(backend: str, scheme: str, persona: Persona, n: int, repeat: int) -> tuple[float, float]:
    items = mission(n)
    ups, downs = [], []
    with MockVehicle(f"{scheme}:127.0.0.1:0", MockConfig(persona=persona)) as mock:
        if backend == "pymavlink":
            link = PymavlinkVehicle.connect(mock.client_url, heartbeat_timeout_s=5)
        else:
            link = MavsdkVehicle.connect(mock.mavsdk_url, heartbeat_timeout_s=5)
        try:
            for _ in range(repeat):
                t0 = time.perf_counter()
                link.upload_mission(items)
                t1 = time.perf_counter()
                got = link.download_mission()
                t2 = time.perf_counter()
                assert len(got) == n
                ups.append(t1 - t0)
                downs.append(t2 - t1)
        finally:
            link.close()
    return statistics.median(ups), statistics.median(downs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[3, 50, 200])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    print(
        f"{'backend':10} {'link':5} {'autopilot':9} {'items':>5} {'upload ms':>10} "
        f"{'ms/item':>8} {'read-back ms':>12}"
    )
    cases = [
        ("pymavlink", "udpin", Persona.px4()),
        ("pymavlink", "tcpin", Persona.px4()),
        ("pymavlink", "udpin", Persona.ardupilot()),
        ("mavsdk", "udpin", Persona.px4()),
        ("mavsdk", "tcpin", Persona.px4()),
    ]
    for backend, scheme, persona in cases:
        for n in args.sizes:
            up, down = run(backend, scheme, persona, n, args.repeat)
            print(
                f"{backend:10} {scheme[:3]:5} {persona.autopilot.value:9} {n:5d} "
                f"{up * 1e3:10.1f} {up * 1e3 / n:8.2f} {down * 1e3:12.1f}"
            )


if __name__ == "__main__":
    main()
