# SPDX-License-Identifier: BSD-3-Clause
"""Parsing pulse uploads: JSON, two-column CSV and NHTSA EV5 headers with channel files; every defect a 422."""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from solver import G0

from ..kit.problems import InvalidScenario
from ..kit.settings import Settings
from .grid import time_order_problem
from .schemas import PulseUpload

UNITS = {"g": G0, "g's": G0, "m/s^2": 1.0, "m/s2": 1.0, "m/s**2": 1.0, "mps2": 1.0}
CFC_CHOICES = ("60", "180", "600", "1000", "none")


def error(pointer: str, field: str, detail: str, code: str, source: str = "body") -> dict[str, Any]:
    return {"source": source, "pointer": pointer, "field": field, "detail": detail, "code": code}


def invalid(detail: str, pointer: str, field: str, code: str, source: str = "body") -> InvalidScenario:
    """A 422 naming the defect."""
    return InvalidScenario(detail, errors=[error(pointer, field, detail, code, source)])


@dataclass
class ChannelData:
    """One parsed channel: time [s] and forward acceleration [m/s^2]."""

    name: str
    description: str
    unit: str
    time: np.ndarray
    acceleration: np.ndarray


@dataclass
class ParsedPulse:
    """A validated upload, not yet stored."""

    name: str
    source: str
    impact_speed: float
    test_mass: float | None
    meta: dict[str, Any] = field(default_factory=dict)
    channels: list[ChannelData] = field(default_factory=list)


def unit_scale(unit: str, pointer: str, field: str) -> float:
    """m/s^2 per unit, or a 422 naming the field."""
    scale = UNITS.get(unit.strip().lower())
    if scale is None:
        raise invalid(f"unknown acceleration unit {unit!r}; use 'g' or 'm/s^2'", pointer, field, "unknown_unit")
    return scale


def check_series(t: np.ndarray, a: np.ndarray, *, where: str, settings: Settings) -> None:
    """Finite, equally long, strictly increasing and within the sample limit."""
    if t.size != a.size:
        raise invalid(
            f"{where}: {a.size} acceleration values for {t.size} times", f"/{where}", where, "length_mismatch"
        )
    if t.size > settings.max_pulse_samples:
        raise invalid(
            f"{where}: {t.size} samples exceed the limit of {settings.max_pulse_samples}",
            f"/{where}",
            where,
            "too_many_samples",
        )
    if t.size < 2:
        raise invalid(f"{where}: at least 2 samples are needed", f"/{where}", where, "too_few_samples")
    bad = np.flatnonzero(~(np.isfinite(t) & np.isfinite(a)))
    if bad.size:
        raise invalid(
            f"{where}: sample {int(bad[0])} is not a finite number", f"/{where}/{int(bad[0])}", where, "not_finite"
        )
    problem = time_order_problem(t)
    if problem is not None:
        i, code, message = problem
        raise invalid(f"{where}: {message} at sample {i}", f"/{where}/{i}", where, code)


def from_json(upload: PulseUpload, settings: Settings) -> ParsedPulse:
    """A JSON upload (already validated by its schema)."""
    t = np.asarray(upload.time, dtype=float)
    a = np.asarray(upload.acceleration, dtype=float) * unit_scale(upload.unit, "/unit", "unit")
    if t.size > settings.max_pulse_samples:
        raise invalid(
            f"{t.size} samples exceed the limit of {settings.max_pulse_samples}", "/time", "time", "too_many_samples"
        )
    ch = ChannelData("acceleration", upload.description, upload.unit, t, a)
    return ParsedPulse(upload.name, "json", upload.impact_speed, upload.test_mass, {}, [ch])


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def from_csv(
    text: str, *, name: str, unit: str, impact_speed: float, test_mass: float | None, settings: Settings
) -> ParsedPulse:
    """Two columns, time [s] and acceleration in ``unit``; an optional header row; ',', ';' or tab separated."""
    scale = unit_scale(unit, "/unit", "unit")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise invalid("the CSV body has no rows", "/body", "body", "empty")
    dialect = "\t" if "\t" in lines[0] else (";" if ";" in lines[0] and "," not in lines[0] else ",")
    rows = list(csv.reader(lines, delimiter=dialect))
    start = 0
    if len(rows[0]) == 2 and (_number(rows[0][0]) is None or _number(rows[0][1]) is None):
        start = 1  # a header row
    if len(rows) - start > settings.max_pulse_samples:
        raise invalid(
            f"{len(rows) - start} samples exceed the limit of {settings.max_pulse_samples}",
            "/body",
            "body",
            "too_many_samples",
        )
    t, a = np.empty(len(rows) - start), np.empty(len(rows) - start)
    for k, row in enumerate(rows[start:]):
        line = k + start + 1
        if len(row) != 2:
            raise invalid(
                f"line {line}: expected 2 columns (time, acceleration), got {len(row)}",
                f"/line/{line}",
                f"line {line}",
                "wrong_columns",
            )
        x, y = _number(row[0]), _number(row[1])
        if x is None or y is None:
            raise invalid(f"line {line}: not a number", f"/line/{line}", f"line {line}", "not_a_number")
        t[k], a[k] = x, y
    check_series(t, a, where="body", settings=settings)
    ch = ChannelData("acceleration", "", unit, t, a * scale)
    return ParsedPulse(name, "csv", impact_speed, test_mass, {}, [ch])


# EV5 --------------------------------------------------------------------------------------------------------------
SECTION = re.compile(r"^-{3,}\s*([A-Z ]+?)\s*-{3,}$")


def _sections(text: str) -> dict[str, list[list[str]]]:
    out: dict[str, list[list[str]]] = {}
    current: str | None = None
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        m = SECTION.match(line)
        if m:
            current = m.group(1)
            out.setdefault(current, [])
        elif current is not None:
            out[current].append([f.strip() for f in line.split("|")])
    return out


@dataclass
class Ev5Channel:
    """One INSTRUMENTATION row of an EV5 header."""

    vehicle: str
    curve: int
    sensor: str
    axis: str
    unit: str
    initial_velocity: float | None
    first_index: int
    last_index: int
    interval: float
    status: str
    description: str


def parse_ev5_header(text: str) -> tuple[dict[str, Any], float, float | None, dict[int, Ev5Channel]]:
    """(meta, impact speed [m/s], test mass [kg], channels by curve number) of an EV5 header, or a 422."""
    sec = _sections(text)
    if "TEST" not in sec or not sec["TEST"] or "INSTRUMENTATION" not in sec:
        raise invalid("the EV5 header has no TEST or INSTRUMENTATION section", "/header", "header", "no_header")
    test = sec["TEST"][0]
    if len(test) < 15:
        raise invalid("the EV5 TEST row has too few fields", "/header", "header", "bad_header")
    meta: dict[str, Any] = {
        "title": test[1],
        "date": test[3],
        "laboratory": test[4],
        "test_reference": test[6],
        "test_type": test[7],
        "configuration": test[8],
    }
    speed_kmh = _number(test[14])
    vehicle = sec.get("VEHICLE") or []
    mass = None
    if vehicle and len(vehicle[0]) > 11:
        mass = _number(vehicle[0][10])
        meta |= {"year": vehicle[0][3], "vin": vehicle[0][6], "curb_mass": _number(vehicle[0][11])}
    channels: dict[int, Ev5Channel] = {}
    for row in sec["INSTRUMENTATION"]:
        if len(row) < 20:
            continue
        curve, nfp, nlp, delt = _number(row[1]), _number(row[14]), _number(row[15]), _number(row[16])
        if curve is None or nfp is None or nlp is None or delt is None or delt <= 0:
            continue
        channels[int(curve)] = Ev5Channel(
            vehicle=row[0],
            curve=int(curve),
            sensor=row[2],
            axis=row[5],
            unit=row[7],
            initial_velocity=_number(row[13]),
            first_index=int(nfp),
            last_index=int(nlp),
            interval=delt * 1e-6,
            status=row[17],
            description=row[-1],
        )
    if not channels:
        raise invalid("the EV5 header lists no instrumentation channels", "/header", "header", "no_channels")
    if speed_kmh is None or not speed_kmh > 0:
        speeds = [c.initial_velocity for c in channels.values() if c.initial_velocity]
        speed_kmh = speeds[0] if speeds else None
    if speed_kmh is None or not 0 < speed_kmh < 400:
        raise invalid("the EV5 header gives no impact speed", "/header", "header", "no_impact_speed")
    if mass is not None and not mass > 0:
        mass = None
    return meta, speed_kmh / 3.6, mass, channels


def _curve_of(filename: str) -> int | None:
    m = re.search(r"\.(\d{1,4})$", filename.strip())
    return int(m.group(1)) if m else None


def parse_channel_file(text: str, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Two whitespace- or comma-separated columns (time [s], value)."""
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    t, y = np.empty(len(lines)), np.empty(len(lines))
    for k, ln in enumerate(lines):
        parts = ln.replace(",", " ").split()
        if len(parts) != 2:
            raise invalid(
                f"{where} line {k + 1}: expected 2 columns (time, value), got {len(parts)}",
                f"/{where}/line/{k + 1}",
                where,
                "wrong_columns",
            )
        x, v = _number(parts[0]), _number(parts[1])
        if x is None or v is None:
            raise invalid(f"{where} line {k + 1}: not a number", f"/{where}/line/{k + 1}", where, "not_a_number")
        t[k], y[k] = x, v
    return t, y


def from_ev5(header: str, files: list[tuple[str, str]], *, name: str | None, settings: Settings) -> ParsedPulse:
    """An EV5 header and channel files ``(filename, text)``; each file's number selects its header row."""
    meta, speed, mass, rows = parse_ev5_header(header)
    if not files:
        raise invalid("upload at least one channel file", "/channels", "channels", "no_channels")
    if len(files) > settings.max_pulse_channels:
        raise invalid(
            f"{len(files)} channel files exceed the limit of {settings.max_pulse_channels}",
            "/channels",
            "channels",
            "too_many_channels",
        )
    channels: list[ChannelData] = []
    for i, (filename, text) in enumerate(files):
        where = f"channels/{i}"
        curve = _curve_of(filename)
        if curve is None or curve not in rows:
            raise invalid(
                f"{filename!r}: no INSTRUMENTATION row for this channel number (files are named "
                "<test>.<curve number>, e.g. v10146.093)",
                f"/{where}",
                where,
                "unknown_channel",
            )
        row = rows[curve]
        scale = unit_scale(row.unit, f"/{where}", where)
        t, y = parse_channel_file(text, where)
        check_series(t, y, where=where, settings=settings)
        t0 = row.first_index * row.interval
        if not (
            math.isclose(t[0], t0, abs_tol=0.5 * row.interval)
            and np.allclose(np.diff(t), row.interval, rtol=1e-3, atol=1e-9)
        ):
            raise invalid(
                f"{filename!r}: its time column does not match the header (first sample {t0:g} s, "
                f"interval {row.interval:g} s)",
                f"/{where}",
                where,
                "header_mismatch",
            )
        cname = f"{curve:03d}"
        if any(c.name == cname for c in channels):
            raise invalid(f"channel {cname} is uploaded twice", f"/{where}", where, "duplicate_channel")
        desc = row.description + (f" ({row.axis})" if row.axis and row.axis not in row.description else "")
        channels.append(ChannelData(cname, desc, row.unit, t, y * scale))
    test_no = re.search(r"Test Number:\s*(\d+)", header)
    if test_no:
        meta["test_number"] = test_no.group(1)
    label = name or meta.get("title") or "EV5 upload"
    return ParsedPulse(str(label)[:200], "ev5", speed, mass, meta, channels)
