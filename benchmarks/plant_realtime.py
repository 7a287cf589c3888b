"""The virtual winch's real-time loop on the host, against cyclictest as the floor.

`pywinch plant` (the C++ core hosted by Python, the host's only way: its kernel has no
SocketCAN for `winch-plant`) runs the default scenario at 1 kHz for ``--seconds`` of real
time, publishing every frame, on two transports the host has: python-can's in-process
``virtual`` bus and its ``udp_multicast`` bus (a kernel socket per frame, in a private
network namespace). Each with and without ``--rt`` (SCHED_FIFO, mlockall). It prints tick
work and wake-up lateness p50/p99/max and overruns from the plant's own statistics.

The floor, measured in the same run: cyclictest (Debian ``rt-tests``) with a 1 ms interval,
as SCHED_OTHER and as SCHED_FIFO priority 80: the wake-up latency of this machine for a C
program that does nothing else.

Goal (issue 4): 0 overruns, tick work p99 ≤ 25 % of the tick (250 µs), lateness p99 ≤ 200 µs.

    .venv/bin/python benchmarks/plant_realtime.py [--seconds 60]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import uuid
from typing import Any

_UDP_CHILD = r"""
import subprocess, sys
subprocess.run("ip link set lo up && ip link set lo multicast on && "
               "ip route add 224.0.0.0/4 dev lo", shell=True, check=True)
sys.exit(subprocess.run(sys.argv[1:]).returncode)
"""


def run_plant(transport: str, rt: bool, seconds: float) -> dict[str, Any]:
    """One run of pywinch plant; its JSON summary."""
    channel = "239.74.163.9" if transport == "udp_multicast" else f"bench-{uuid.uuid4().hex[:8]}"
    cmd = [sys.executable, "-m", "pywinch", "plant", "-i", transport, "-c", channel,
           "--duration", str(seconds), "--json"]  # fmt: skip
    if rt:
        cmd.append("--rt")
    if transport == "udp_multicast":
        cmd = ["unshare", "-n", sys.executable, "-c", _UDP_CHILD, *cmd]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds * 4 + 120)
    if proc.returncode != 0:
        raise SystemExit(f"plant run failed ({' '.join(cmd)}):\n{proc.stderr}")
    summary: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    warnings = [line for line in proc.stderr.splitlines() if "--rt" in line or "slack" in line]
    summary["rt_messages"] = warnings
    return summary


def run_cyclictest(priority: int, seconds: float) -> dict[str, float]:
    """cyclictest, one thread, 1 ms interval: p50/p99/max wake-up latency in µs."""
    cmd = ["cyclictest", "-q", "-m", "-t", "1", "-i", "1000", "-p", str(priority),
           "-D", str(int(seconds)), "-h", "20000"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds * 2 + 60)
    if proc.returncode != 0:
        raise SystemExit(f"cyclictest failed: {proc.stderr}")
    counts: list[tuple[int, int]] = []
    for line in proc.stdout.splitlines():
        m = re.match(r"^(\d+)\s+(\d+)\s*$", line)
        if m:
            counts.append((int(m[1]), int(m[2])))
    total = sum(c for _, c in counts)
    overflow = re.search(r"# Histogram Overflows: (\d+)", proc.stdout)
    total_all = total + (int(overflow[1]) if overflow else 0)
    max_m = re.search(r"# Max Latencies: (\d+)", proc.stdout)

    def quantile(q: float) -> float:
        seen = 0
        for us, c in counts:
            seen += c
            if seen >= q * total_all:
                return float(us)
        return float("inf")

    return {"p50_us": quantile(0.5), "p99_us": quantile(0.99),
            "max_us": float(max_m[1]) if max_m else float("nan"), "cycles": total_all}  # fmt: skip


def main() -> int:
    """Run everything and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="length of each run")
    args = parser.parse_args()
    if shutil.which("cyclictest") is None:
        print("cyclictest is not installed: Debian package rt-tests (make setup installs it)")
        return 2
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"each run {args.seconds:g} s at 1 kHz; goal: 0 overruns, work p99 <= 250 us, "
          "lateness p99 <= 200 us")  # fmt: skip
    floor = {p: run_cyclictest(p, args.seconds) for p in (0, 80)}
    for prio, r in floor.items():
        policy = "SCHED_OTHER" if prio == 0 else "SCHED_FIFO 80"
        print(f"  cyclictest {policy:<13} latency p50 {r['p50_us']:6.0f}  p99 {r['p99_us']:6.0f}  "
              f"max {r['max_us']:6.0f} us  ({r['cycles']:.0f} cycles)")  # fmt: skip
    for transport in ("virtual", "udp_multicast"):
        for rt in (False, True):
            s = run_plant(transport, rt, args.seconds)
            work, late = s["work"], s["late"]
            label = f"pywinch plant -i {transport}{' --rt' if rt else ''}"
            print(f"  {label:<36} work p50 {work['p50_us']:5.0f} p99 {work['p99_us']:5.0f} "
                  f"max {work['max_us']:6.0f} us | lateness p50 {late['p50_us']:5.0f} "
                  f"p99 {late['p99_us']:5.0f} max {late['max_us']:6.0f} us | overruns "
                  f"{s['overruns']} of {s['ticks']} | frames {s['frames_sent']}, "
                  f"send errors {s['send_errors']}")  # fmt: skip
            for line in s["rt_messages"]:
                print(f"      {line}")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
