"""The live monitor (``pywinch monitor``): its loop, its state and their rendering.

:func:`watch` is the monitor's use of the live loop (:func:`pywinch.diagnosis.live.run_live`,
listen-only): every frame received is counted, and every :data:`REFRESH_S` the dashboard's
state goes to a hook. :class:`BusCounter` counts what arrives (frames and bits per second
over the last second, the latest frame of every identifier, wrong lengths per message);
:func:`snapshot` reads a :class:`~pywinch.diagnosis.session.DiagnosisSession` and a counter
into a plain :class:`MonitorState`; :func:`render` turns that into a rich renderable that
fits an 80x24 terminal. Those two are pure (no bus, no clock of their own), so the
dashboard can be rendered to a recording console in tests.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cache

import can
from cantools.database.can import Database, Message
from rich.console import Group, RenderableType
from rich.rule import Rule
from rich.table import Table
from rich.text import Text

from pywinch.busload import frame_bits_worst_case
from pywinch.contract import AlarmIsolation, Signal
from pywinch.contract import Message as BusMessage
from pywinch.dbc import SENSOR_MESSAGES
from pywinch.diagnosis.decoder import decode_numbers
from pywinch.diagnosis.isolation import Isolation
from pywinch.diagnosis.live import run_live
from pywinch.diagnosis.session import DiagnosisSession
from pywinch.link import BusLink

__all__ = [
    "REFRESH_S",
    "BusCounter",
    "MonitorState",
    "ResidualRow",
    "fault_descriptions",
    "gateway_diagnosis_text",
    "ranking_brief",
    "render",
    "snapshot",
    "watch",
]

#: Seconds between two renderings of the dashboard.
REFRESH_S = 0.25

#: Short names of the sensor messages in the lost-frames line.
SHORT: dict[str, str] = {
    BusMessage.DRIVE_CURRENTS: "Cur",
    BusMessage.DRIVE_VOLTAGES: "Volt",
    BusMessage.DRIVE_ROTOR_ENCODER: "Rot",
    BusMessage.DRUM_ENCODER_POSITION: "Drum",
    BusMessage.BEARING1_DISPLACEMENT: "Brg1",
    BusMessage.BEARING2_DISPLACEMENT: "Brg2",
    BusMessage.DEPTH_PAYLOAD: "Dpth",
}

# (label, signals, format) of the measurement lines
_MEASUREMENTS = (
    ("i_a/b/c", ("i_a", "i_b", "i_c"), "{:7.3f}"),
    ("v_a/b/c", ("v_a", "v_b", "v_c"), "{:7.2f}"),
    ("theta_r", ("theta_r",), "{:10.4f}"),
    ("theta_d", ("theta_d",), "{:10.4f}"),
    ("x/y_inn", ("x_inn", "y_inn"), "{:7.2f}"),
    ("x/y_inn2", ("x_inn2", "y_inn2"), "{:7.2f}"),
    ("z_pl", ("z_pl",), "{:9.4f}"),
)
_BAR = 20  # cells of a CUSUM bar
_AT_H = 15  # the cell where the threshold is


class BusCounter:
    """Frames and bits per second (sliding one second), latest frames, wrong lengths."""

    def __init__(self, db: Database, window: float = 1.0) -> None:
        self.db = db
        self.window = window
        self.total = 0
        self.first_timestamp: float | None = None
        self.last_wall: float | None = None
        self.latest: dict[int, bytes] = {}
        self.wrong_length: dict[str, int] = {}
        self._recent: deque[tuple[float, int]] = deque()  # (wall time, bits)
        self._bits = 0
        self._length = {m.frame_id: (m.name, m.length) for m in db.messages}

    def note(
        self, wall: float, timestamp: float, frame_id: int, data: bytes, extended: bool = False
    ) -> None:
        """One received frame at wall-clock time ``wall``."""
        self.total += 1
        if self.first_timestamp is None:
            self.first_timestamp = timestamp
        self.last_wall = wall
        bits = frame_bits_worst_case(len(data), extended)
        self._recent.append((wall, bits))
        self._bits += bits
        known = self._length.get(frame_id)
        if known is not None and not extended:
            if len(data) == known[1]:
                self.latest[frame_id] = data
            else:
                self.wrong_length[known[0]] = self.wrong_length.get(known[0], 0) + 1
        self._expire(wall)

    def _expire(self, now: float) -> None:
        while self._recent and self._recent[0][0] < now - self.window:
            self._bits -= self._recent.popleft()[1]

    def rates(self, now: float) -> tuple[float, float]:
        """(frames/s, bits/s) over the last window."""
        self._expire(now)
        return len(self._recent) / self.window, self._bits / self.window

    def decoded(self, name: str, choices: bool = False) -> dict[str, float | str] | None:
        """The latest frame of message ``name``, decoded, or None."""
        msg: Message = self.db.get_message_by_name(name)
        data = self.latest.get(msg.frame_id)
        if data is None:
            return None
        try:
            if choices:
                out = msg.decode(data, decode_choices=True)
                return {k: v if isinstance(v, int | float) else str(v) for k, v in out.items()}  # type: ignore[union-attr]
            return dict(decode_numbers(msg, data))
        except Exception:  # an undecodable frame shows as missing
            return None


@dataclass(frozen=True)
class ResidualRow:
    """One residual: CUSUM value against threshold and its state."""

    name: str
    g: float
    h: float
    fired: bool  # latched since the last acknowledge
    above: bool  # above threshold now
    state: str  # running, warm-up, suspended, n/a


@dataclass
class MonitorState:
    """Everything the dashboard shows, as plain data."""

    source: str
    elapsed: float  # wall seconds since the monitor started
    plant_time: float | None  # seconds since the first frame (frame timestamps)
    measurements: list[tuple[str, str]]  # (label, values with unit)
    residuals: list[ResidualRow]
    faults: tuple[str, ...]
    outcome: str
    candidates: tuple[str, ...]
    description: str
    latched: bool
    alarm_time: float | None
    frames_per_s: float
    load: float  # fraction of the bitrate (worst-case stuffing)
    bitrate: int
    frames: int
    lost: dict[str, int]
    sensors_lost: tuple[str, ...]
    invalid: int
    wrong_length: int
    gateway: str
    events: list[str] = field(default_factory=list)
    silent_for: float | None = None  # wall seconds since the last frame, if > 1 s
    bus_trouble: str | None = None  # what is wrong with the bus now (pywinch.link)
    frames_dropped: int = 0  # frames the receive queue dropped
    # the ranking's leader, its confidence and its size (ranking_brief; "": none yet)
    ranking: str = ""


def _fmt_values(fmt: str, values: list[float | None], unit: str) -> str:
    parts = ["      —" if v is None else fmt.format(v) for v in values]
    return " ".join(p.strip() if len(values) == 1 else p for p in parts) + (
        f" {unit}" if unit else ""
    )


def _measurements(counter: BusCounter) -> list[tuple[str, str]]:
    units = {s.name: s.unit or "" for m in counter.db.messages for s in m.signals}
    stream = {s.name: m.name for m in counter.db.messages for s in m.signals}
    cache: dict[str, dict[str, float | str] | None] = {}
    out: list[tuple[str, str]] = []
    for label, names, fmt in _MEASUREMENTS:
        values: list[float | None] = []
        for n in names:
            msg = stream.get(n)
            if msg is None:
                values.append(None)
                continue
            if msg not in cache:
                cache[msg] = counter.decoded(msg)
            dec = cache[msg]
            v = dec.get(n) if dec else None
            values.append(float(v) if isinstance(v, int | float) else None)
        out.append((label, _fmt_values(fmt, values, units.get(names[0], ""))))
    status = (
        counter.decoded(BusMessage.DRIVE_STATUS, choices=True)
        if BusMessage.DRIVE_STATUS in stream.values()
        else None
    )
    if status:
        mass = status.get(Signal.drive_payload_mass, 0.0)
        out.append(("drive", f"{status.get(Signal.drive_state)} {status.get(Signal.drive_profile)} "
                             f"{float(mass):.1f} kg"))  # fmt: skip
    else:
        out.append(("drive", f"no {BusMessage.DRIVE_STATUS} yet"))
    return out


def _gateway(counter: BusCounter) -> str:
    names = {m.name for m in counter.db.messages}
    if BusMessage.GW_STATUS not in names:
        return "no gateway messages in the DBC"
    status = counter.decoded(BusMessage.GW_STATUS, choices=True)
    alarm = (
        counter.decoded(BusMessage.GW_ALARM, choices=True) if BusMessage.GW_ALARM in names else None
    )
    if status is None and alarm is None:
        return (
            f"gateway: no {BusMessage.GW_STATUS}/{BusMessage.GW_ALARM} seen "
            "(no diagnose service on the bus)"
        )
    text = f"gateway: {status.get(Signal.gw_state)}" if status else "gateway:"
    if alarm:
        latched = "latched" if int(alarm.get(Signal.alarm_latched, 0)) else "not latched"
        text += f", {BusMessage.GW_ALARM} {alarm.get(Signal.alarm_isolation)} {latched}"
    diagnosis = (
        counter.decoded(BusMessage.GW_DIAGNOSIS, choices=True)
        if BusMessage.GW_DIAGNOSIS in names
        else None
    )
    if diagnosis and int(diagnosis.get(Signal.diag_latched, 0)):
        text += f", {gateway_diagnosis_text(counter.db, diagnosis)}"
    return text


def gateway_diagnosis_text(db: Database, values: Mapping[str, float | str]) -> str:
    """A decoded GW_Diagnosis (choices as names) in a few words, e.g. ``lead f1 p 0.99:
    10.4±0.1 Ohm`` (the fault's own unit, as on the bus); ``no leader`` when it names none.
    The trend is left to the decoded frame (``pywinch decode``): the line has no room."""
    lead = str(values.get(Signal.diag_fault, "none"))
    if lead in ("none", "0"):
        return "no leader"
    text = f"lead {lead} p {float(values.get(Signal.diag_confidence, 0.0)):.2f}"
    if not int(values.get(Signal.diag_estimated, 0)):
        return text
    msg = db.get_message_by_name(BusMessage.GW_DIAGNOSIS)
    page = {s.name.rsplit("_", 1)[-1]: s for s in msg.signals if s.name.startswith(f"diag_{lead}_")}
    if {"value", "sigma2"} <= set(page):
        value, sigma2 = float(values[page["value"].name]), float(values[page["sigma2"].name])
        text += f": {value:.3g}±{sigma2:.2g} {page['value'].unit or ''}".rstrip()
    return text


def snapshot(
    session: DiagnosisSession,
    counter: BusCounter,
    now_wall: float,
    *,
    source: str = "",
    started: float | None = None,
    bitrate: int = 1_000_000,
) -> MonitorState:
    """The dashboard's state now (``now_wall``: the wall clock of ``counter.note``)."""
    status = session.status()
    design = session.design
    alarms = session.alarms
    t0 = counter.first_timestamp
    rows: list[ResidualRow] = []
    for r in design.residuals:
        state = status.residual_state(r)
        if state == "n/a":
            rows.append(ResidualRow(r, 0.0, math.inf, False, False, "n/a"))
            continue
        rows.append(
            ResidualRow(
                r,
                status.cusum[r],
                status.thresholds[r],
                r in status.fired,
                r in status.above,
                state,
            )
        )
    iso = alarms.isolation if (alarms.latched or alarms.acknowledged) else status.isolation
    ranked = alarms.diagnosis_isolation() if alarms.latched else status.isolation
    last_alarm = next((e for e in reversed(alarms.events) if e.kind in ("raised", "updated")), None)
    descriptions = fault_descriptions()
    desc = descriptions.get(iso.candidates[0], "") if len(iso.candidates) == 1 else ""
    fps, bps = counter.rates(now_wall)
    events: list[str] = []
    for ev in alarms.events[-3:]:
        rel = ev.time - t0 if t0 is not None else ev.time
        what = ", ".join(ev.isolation.candidates) or "-"
        if ev.kind.startswith("sensor"):
            events.append(f"{f't+{rel:.3f} s':<13} {ev.kind:<15} {', '.join(ev.sensors)}")
        else:
            events.append(f"{f't+{rel:.3f} s':<13} {ev.kind:<15} {','.join(ev.residuals) or '-'}  "
                          f"{ev.isolation.outcome_name} {what}")  # fmt: skip
    silent = None
    if counter.last_wall is not None and now_wall - counter.last_wall > 1.0:
        silent = now_wall - counter.last_wall
    plant = (session.now - t0) if t0 is not None and counter.total else None
    return MonitorState(
        source=source,
        elapsed=(now_wall - started) if started is not None else 0.0,
        plant_time=plant,
        measurements=_measurements(counter),
        residuals=rows,
        faults=tuple(design.faults),
        outcome=iso.outcome_name,
        candidates=tuple(iso.candidates),
        description=desc,
        latched=alarms.latched,
        alarm_time=(last_alarm.time - t0) if last_alarm and t0 is not None else None,
        frames_per_s=fps,
        load=bps / bitrate,
        bitrate=bitrate,
        frames=counter.total,
        lost={n: status.lost_by_message.get(n, 0) for n in SENSOR_MESSAGES},
        sensors_lost=status.lost_streams,
        invalid=status.frames_invalid,
        wrong_length=sum(counter.wrong_length.values()),
        gateway=_gateway(counter),
        events=events,
        silent_for=silent,
        bus_trouble=status.bus_trouble,
        frames_dropped=status.rx_dropped,
        ranking=ranking_brief(ranked),
    )


def watch(
    bus: can.BusABC | BusLink,
    session: DiagnosisSession,
    counter: BusCounter,
    *,
    duration: float | None = None,
    should_stop: Callable[[], bool] | None = None,
    on_refresh: Callable[[MonitorState], None] | None = None,
    source: str = "",
    bitrate: int = 1_000_000,
) -> MonitorState:
    """Receive until ``duration`` or ``should_stop`` (the live loop, listen-only: nothing is
    ever sent); ``on_refresh`` gets the dashboard's state at once and every
    :data:`REFRESH_S`; returns the last state."""
    started = time.monotonic()

    def note(msg: can.Message) -> None:
        data = bytes(msg.data)
        counter.note(time.monotonic(), msg.timestamp, msg.arbitration_id, data,
                     msg.is_extended_id)  # fmt: skip

    def state() -> MonitorState:
        return snapshot(session, counter, time.monotonic(), source=source, started=started,
                        bitrate=bitrate)  # fmt: skip

    def refresh() -> None:
        if on_refresh is not None:
            on_refresh(state())

    refresh()
    run_live(session, bus, listen_only=True, duration=duration, should_stop=should_stop,
             on_frame=note, on_period=refresh if on_refresh is not None else None,
             period=REFRESH_S)  # fmt: skip
    return state()


@cache
def fault_descriptions() -> dict[str, str]:
    """Fault descriptions (table 2.4), loaded once (``pywinch monitor`` calls it before it
    starts receiving, so the import does not stall the first refresh)."""
    try:
        from pywinch.plant import FAULTS
    except ImportError:  # the C++ core is not built
        return {}
    return {n: f.description for n, f in FAULTS.items()}


# ---- rendering ---------------------------------------------------------------------------
def _bar(row: ResidualRow) -> Text:
    text = Text()
    if row.state in ("n/a", "suspended", "warm-up"):
        style = "yellow" if row.state == "suspended" else "dim"
        text.append(f"{row.state:^{_BAR + 1}}", style=style)
        return text
    x = row.g / row.h if row.h > 0 else 0.0
    # linear up to the threshold, then logarithmic: the last cells are 10, 100, 1000 h
    above = min(1.0, math.log10(x) / 3.0) if x > 1.0 else 0.0
    cells = round(min(x, 1.0) * _AT_H + (_BAR - _AT_H) * above)
    color = "green" if x < 0.5 else "yellow" if x <= 1.0 else "bold red"
    for k in range(_BAR):
        if k == _AT_H:
            text.append("│", style="red")
        text.append("█" if k < cells else "·", style=color if k < cells else "grey42")
    return text


def _ratio(row: ResidualRow) -> str:
    if row.state != "running":
        return ""
    x = row.g / row.h if row.h > 0 else 0.0
    return f"{x:5.2f}" if x < 10 else f"{x:5.0f}" if x < 1e5 else " >1e5"


def _lamp(lit: bool, name: str, *, unavailable: bool = False, suspended: bool = False) -> Text:
    if unavailable:
        return Text(f"-{name}", style="dim")
    if suspended:
        return Text(f"◌{name}", style="yellow")
    return Text(f"●{name}", style="bold red") if lit else Text(f"○{name}", style="grey50")


def _header(s: MonitorState) -> Text:
    t = Text(no_wrap=True, overflow="ellipsis")
    if s.latched:
        t.append(" ALARM ", style="bold white on red")
    elif s.sensors_lost:
        t.append(" SENSOR LOST ", style="bold black on yellow")
    else:
        t.append(" OK ", style="bold white on green")
    t.append(" pywinch monitor", style="bold")
    up = f"up {int(s.elapsed) // 60:02d}:{int(s.elapsed) % 60:02d}"
    plant = f"t+{s.plant_time:.1f} s" if s.plant_time is not None else "no frames yet"
    t.append(f"  {plant}  {up}  viewer: sends nothing  {s.source}")
    return t


def _outcome(s: MonitorState) -> Text:
    """The outcome in words, the ranking's leader and size right after it (when named),
    then the alarm's time and state: one line, cut with an ellipsis if it must be."""
    when = f"  alarm t+{s.alarm_time:.2f} s" if s.alarm_time is not None else ""
    state = "  latched" if s.latched else ""
    ranking = f"  {s.ranking}" if s.ranking else ""
    if s.outcome == AlarmIsolation.isolated.name and s.candidates:
        # the ranking's estimate says what the fault does: the description gives way to it
        desc = f" {s.description}" if s.description and not s.ranking else ""
        text = Text(f"ISOLATED {s.candidates[0]}{desc}{ranking}{when}{state}", style="bold red")
    elif s.outcome == AlarmIsolation.fault_group.name:
        text = Text(f"FAULT GROUP {' '.join(s.candidates)}{ranking}{when}{state}",
                    style="bold dark_orange")  # fmt: skip
    elif s.outcome == AlarmIsolation.unexplained.name:
        text = Text(f"UNEXPLAINED: no single fault explains it{when}{state}", style="bold red")
    else:
        return Text("no fault: no residual above its threshold", style="green")
    text.no_wrap, text.overflow = True, "ellipsis"
    return text


def ranking_brief(iso: Isolation) -> str:
    """The ranking's leader in a few words for the dashboard ("" without one), e.g.
    ``lead f1 p 1.00: 10.4±1.1 Ω (15.6 Ω)``, a trend as ``↑0.5 Ω/min`` when it is
    significant."""
    if iso.leading is None:
        return ""
    conf = f" p {iso.confidence:.2f}" if iso.confidence is not None else ""
    text = f"lead {iso.leading}{conf}"
    est = iso.estimate
    if est is None or not est.estimated or not math.isfinite(est.value):
        return text
    text += f": {est.value:.3g}±{est.two_sigma:.2g} {est.unit}"
    if est.absolute is not None:
        text += f" ({est.absolute:.3g} {est.absolute_unit})"
    if abs(est.trend_per_min) > est.trend_two_sigma:
        arrow = "↑" if est.trend_per_min > 0 else "↓"
        text += f" {arrow}{abs(est.trend_per_min):.2g} {est.unit}/min"
    return text


def render(s: MonitorState) -> RenderableType:
    """The dashboard for ``s``: 23 lines of at most 80 columns (up to 10 residuals: each
    residual beyond 8 takes one of the 3 event lines)."""
    meas = Table.grid(padding=(0, 1))
    meas.add_column(style="cyan", no_wrap=True, width=8)
    meas.add_column(no_wrap=True, width=28)
    meas.add_row(Text("signal", style="bold"), Text("latest value", style="bold"))
    for label, value in s.measurements:
        meas.add_row(label, value)
    res = Table.grid(padding=(0, 1))
    res.add_column(no_wrap=True, width=5)
    res.add_column(no_wrap=True, width=_BAR + 1)
    res.add_column(no_wrap=True, width=5, justify="right")
    res.add_row(Text("CUSUM", style="bold"), Text("g vs threshold h (│)", style="bold"),
                Text("g/h", style="bold"))  # fmt: skip
    for row in s.residuals:
        lamp = _lamp(row.fired or row.above, row.name, unavailable=row.state == "n/a",
                     suspended=row.state == "suspended")  # fmt: skip
        res.add_row(lamp, _bar(row), _ratio(row))
    top = Table.grid(padding=(0, 2))
    top.add_column(width=37)
    top.add_column(width=37)
    top.add_row(meas, res)
    lamps = Text("residuals ", style="bold")
    for row in s.residuals:
        lamps.append_text(_lamp(row.fired, row.name, unavailable=row.state == "n/a",
                                suspended=row.state == "suspended"))  # fmt: skip
        lamps.append(" ")
    faults = Text("faults    ", style="bold")
    for f in s.faults:
        if f in s.candidates and s.outcome == AlarmIsolation.isolated.name:
            faults.append(f"●{f}", style="bold white on red")
        elif f in s.candidates:
            faults.append(f"◐{f}", style="bold dark_orange")
        else:
            faults.append(f"○{f}", style="grey50")
        faults.append(" ")
    bus = Text()
    bus.append(f"{s.frames_per_s:,.0f} frames/s", style="bold")
    bus.append(f"  load ≈ {100 * s.load:.1f} % of {s.bitrate / 1e6:g} Mbit/s"
               f"  {s.frames:,} frames  invalid {s.invalid + s.wrong_length}")  # fmt: skip
    if s.frames_dropped:
        bus.append(f"  dropped {s.frames_dropped:,}", style="bold dark_orange")
    if s.bus_trouble is not None:
        bus.append(f"  BUS: {s.bus_trouble}", style="bold red")
    if s.silent_for is not None:
        bus.append(f"  SILENT {s.silent_for:.0f} s", style="bold red")
    lost = Text("lost ")
    for name in SENSOR_MESSAGES:
        short = SHORT.get(name, name[:4])
        if name in s.sensors_lost:
            lost.append(f"{short} LOST", style="bold black on yellow")
        else:
            n = s.lost.get(name, 0)
            lost.append(f"{short} {n}", style="red" if n else "")
        lost.append("  ")
    budget = max(1, 3 - max(0, len(s.residuals) - 8))  # event lines that still fit 24 rows
    shown = s.events[-budget:] if s.events else []
    events: list[RenderableType] = [Text(e, no_wrap=True, overflow="ellipsis") for e in shown]
    while len(events) < budget:
        events.append(Text("—" if not s.events and not events else "", style="dim"))
    return Group(
        _header(s),
        top,
        Rule("alarm lamps", style="grey42", align="left"),
        lamps,
        faults,
        _outcome(s),
        Rule("bus", style="grey42", align="left"),
        bus,
        lost,
        Text(s.gateway, no_wrap=True, overflow="ellipsis", style="dim"),
        Rule("events", style="grey42", align="left"),
        *events,
        Text("Ctrl-C quits", style="dim"),
    )
