"""Mission uploads over a lossy link (issue 9, item 9): success rate and time per loss level and
mission size, through a proxy that drops each datagram with the given probability in both
directions and duplicates and reorders 5 % (groundstation/lossyproxy.py), against the real
pair (at --speed 1 by default: the transfer's timers are wall time). Printed, never asserted (tests/test_hostile_sitl.py and
tests/test_mission_transfer.py assert the smaller cases).

    python -m groundstation.bench_lossy [--trials 3] [--sizes 10,100,500] [--losses 10,20,40]
    scripts/bench --lossy

An upload counts as a success when the vehicle ACKs it and a download over a clean link gives
the items back. Expect about 0.25 s x (1 / (1 - loss)^2 - 1) per item: at 40 % loss a 500-item
upload takes minutes.
"""
from __future__ import annotations

import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

from groundstation.client import Gcs
from groundstation.launcher import Sitl, SitlConfig, free_udp_port
from groundstation.lossyproxy import LossyProxy
from groundstation.missionclient import MissionError, download, upload
from quadcommon import mission as mi
from quadcommon.cli import Parser


def _items(n: int, salt: int) -> list:
    return [mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, 0.1, 0.5, 0.0, math.nan, float(k % 20),
                           float(k // 20), -5.0 - 0.001 * salt) for k in range(n)]


def measure(losses=(0.1, 0.2, 0.4), sizes=(10, 100, 500), trials: int = 3, seed: int = 1, speed: str = "1",
            log=print) -> list[dict]:
    """One dict per (loss, size): successes, trials, and the upload times (s) of the successes."""
    clients, proxies = [], []
    sitl = None
    results = []
    try:
        for k, loss in enumerate(losses):
            c = Gcs("udpin:127.0.0.1:0")
            clients.append(c)
            proxies.append(LossyProxy(("127.0.0.1", c.conn.port.getsockname()[1]), drop=loss, dup=0.05,
                                      reorder=0.05, seed=seed + k))
        clean = Gcs("udpin:127.0.0.1:0")
        clients.append(clean)
        cfg = SitlConfig(speed=speed, gcs_port=clean.conn.port.getsockname()[1], api_port=free_udp_port(),
                         sim_port=free_udp_port(),
                         extra_out=[f"udpout:127.0.0.1:{p.vehicle_port}" for p in proxies])
        with tempfile.TemporaryDirectory() as d:
            log_file = open(Path(d) / "sitl.log", "w")
            sitl = Sitl(cfg, log=log_file)
            sitl.start_ready(30.0)
            clean.wait_heartbeat(10.0)
            for loss, client in zip(losses, clients):
                client.wait_heartbeat(30.0)
                for n in sizes:
                    times, ok = [], 0
                    for t in range(trials):
                        items = _items(n, t)
                        t0 = time.monotonic()
                        try:
                            upload(client, items)
                            took = time.monotonic() - t0
                            back = download(clean)
                            if len(back) == n and math.isclose(back[-1].z, items[-1].z, abs_tol=1e-4):
                                ok += 1
                                times.append(took)
                        except MissionError:
                            pass
                    r = dict(loss=loss, items=n, ok=ok, trials=trials, times=times)
                    results.append(r)
                    log(_line(r))
            log_file.close()
    finally:
        if sitl is not None:
            sitl.stop()
        for p in proxies:
            p.close()
        for c in clients:
            c.close()
    return results


def _line(r: dict) -> str:
    t = r["times"]
    spread = (f"median {statistics.median(t):.1f} s, max {max(t):.1f} s" if t else "no successes")
    return (f"  {r['loss'] * 100:.0f} % loss, {r['items']:>3} items: {r['ok']}/{r['trials']} uploads completed; "
            f"{spread}")


def main(argv: list[str] | None = None) -> int:
    p = Parser(prog="python -m groundstation.bench_lossy", description="Mission uploads through a lossy proxy.")
    p.add_argument("--trials", type=int, default=3, help="uploads per case (default 3)")
    p.add_argument("--sizes", default="10,100,500", help="mission sizes (default 10,100,500)")
    p.add_argument("--losses", default="10,20,40", help="loss percentages, each way (default 10,20,40)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--speed", default="1", help="the pair's --speed (default 1: the transfer's timers are wall "
                   "time, so the figures do not depend on it, and a pair at max keeps two cores busy)")
    args = p.parse_args(argv)
    try:
        sizes = tuple(int(s) for s in args.sizes.split(","))
        losses = tuple(float(s) / 100.0 for s in args.losses.split(","))
    except ValueError:
        p.error("--sizes and --losses are comma-separated numbers")
    if args.trials < 1 or not all(0 < n <= mi.MAX_ITEMS for n in sizes) or not all(0 <= x < 1 for x in losses):
        p.error(f"--trials >= 1, sizes in 1..{mi.MAX_ITEMS}, losses in [0, 100)")
    print(f"mission upload through a lossy proxy (both directions; 5 % duplicated, 5 % reordered), "
          f"--speed {args.speed}")
    measure(losses, sizes, args.trials, args.seed, args.speed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
