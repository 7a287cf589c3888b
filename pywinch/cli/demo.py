"""``pywinch demo``: the whole HIL loop on the embedded default bus, in real time.

The virtual winch (the C++ plant through the pybind11 module, hosted as by ``pywinch
plant``) sends its sensor frames on python-can's in-process ``virtual`` bus; the diagnosis
service (as ``pywinch diagnose``) receives them on the same bus, computes the residuals and
CUSUMs, isolates the fault and sends its GW_Alarm/GW_Status frames back, which the plant
logs. Every second a line shows the plant's signals and the diagnosis's state; at the end,
the alarms raised and the isolated fault against the one the scenario injected.
"""

from __future__ import annotations

import argparse

from pywinch.cli._common import number
from pywinch.contract import Message
from pywinch.demo import Demo, DemoStatus
from pywinch.diagnosis.alarms import AlarmEvent

__all__ = ["add_parser", "run"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subparsers.add_parser(
        "demo",
        help="the HIL loop (plant -> CAN -> diagnosis -> alarms) on the embedded virtual bus",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--scenario", default="demo", help="scenario name or file (default demo)")
    parser.add_argument("--channel", default="pywinch-demo", help="virtual bus channel name")
    parser.add_argument(
        "--duration", type=number("--duration", above=0), default=None, help="plant seconds to run"
    )
    parser.set_defaults(func=run)


def _bar(ratio: float, width: int = 10) -> str:
    filled = min(width, round(width * min(max(ratio, 0.0), 1.0)))
    return "#" * filled + "." * (width - filled) + ("!" if ratio >= 1.0 else " ")


def _status_line(s: DemoStatus) -> str:
    parts = [f"t={s.plant_time:5.1f}s"]
    if s.measured:
        parts.append(f"z_pl={s.z_pl:6.3f}m I_rms={s.i_rms:5.3f}A")
    if s.cusum_ratios:
        parts.append(" ".join(f"{r}:{_bar(ratio)}" for r, ratio in s.cusum_ratios))
    parts.append(f"[{s.outcome}{': ' + ','.join(s.candidates) if s.candidates else ''}]")
    return "  ".join(parts)


def _event_line(ev: AlarmEvent, t0: float) -> str:
    cand = ", ".join(ev.isolation.candidates) or "-"
    what = (
        f"sensors {', '.join(ev.sensors)}" if ev.sensors else f"residuals {','.join(ev.residuals)}"
    )
    return (
        f"  ALARM {ev.kind} at t={ev.time - t0:.2f}s: {what} -> {ev.isolation.outcome_name} {cand}"
    )


def run(args: argparse.Namespace) -> int:
    """Run plant and diagnosis together on the virtual bus for the scenario's duration."""
    demo = Demo(args.scenario, args.channel, args.duration)
    sc, design = demo.scenario, demo.design
    faults = ", ".join(f"{e.fault} {e.mode} {e.value:g} at {e.onset:g} s" for e in sc.faults)
    print(f"pywinch demo: scenario {sc.name!r}: {sc.description or ''}")
    print(f"  injected: {faults or 'nothing'}; {demo.duration:g} s of plant time in real time")
    print(
        f"  plant -> python-can virtual bus '{args.channel}' -> diagnosis "
        f"({len(design.residuals)} residuals: {' '.join(design.residuals)}) -> {Message.GW_ALARM}\n"
    )
    result = demo.run(
        on_event=lambda ev, t0: print(_event_line(ev, t0), flush=True),
        on_status=lambda s: print("  " + _status_line(s), flush=True),
    )
    st = result.stats
    print(
        f"\nframes received {st.frames}, samples {st.samples}, lost {st.lost}, "
        f"invalid {st.invalid}; gateway frames sent {result.gateway_frames_sent}"
    )
    for inj in result.injected:
        delay = (
            f"detected {inj.detected_after:+.2f} s after the onset"
            if inj.detected_after is not None
            else "not detected"
        )
        print(f"injected {inj.fault} at {inj.onset:g} s: {delay}")
    print(
        f"alarms raised: {result.raised}; "
        f"plant saw gateway alarm frames: {'yes' if result.plant_saw_alarms else 'no'}"
    )
    iso = result.isolation
    verdict = (
        f"isolated fault: {', '.join(iso.candidates)}" if iso.candidates else "no fault isolated"
    )
    print(f"{verdict} ({iso.outcome_name})")
    return 0 if result.ok else 1
