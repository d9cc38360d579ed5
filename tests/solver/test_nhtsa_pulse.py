# SPDX-License-Identifier: BSD-3-Clause
"""NHTSA test 10146 (2018 Toyota Camry LE, 56 km/h full frontal rigid barrier): severity of channels 093, 094
and of their mean, pinned, plus physical plausibility bounds.

The data is the copy in ``tests/data/nhtsa-10146/`` (public domain, as in ``../shared/data/nhtsa-10146/``);
``CRASHLPM_NHTSA_10146`` overrides the directory. A missing directory is a failure, not a skip.
``docs/validation.md`` reports the same figures and the commands that reproduce them.

The channels are read by a small EV5 reader written here (the solver does not depend on the service), and
processed as ``GET /v1/pulses/{id}/metrics?mean=true`` does: values in g times G0, the mean sample by sample
(``service.pulses.service.mean_of``), the pre-impact mean (t < 0) removed from each series, the default filter classes.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from solver import G0, SEVERITY_KEYS, cfc_filter, integrate, remove_bias, severity

from ..accuracy import PINNED, PULSE, SAME, assert_close_to_scale
from ..nhtsa import DATA

CHANNELS = ("093", "094")

# (value, time) of every metric with the default classes (CFC 60 peak, 180 integration, clips and ASI, 1000 HIC;
# J211 constants; odd padding of 10 ms). Units: m/s^2, m/s, s, m; COR, HIC and ASI are dimensionless.
PINS = {
    "093": {
        "peak_deceleration": (445.4059107, 0.063),
        "delta_v": (18.36635952, 0.1129866154),
        "time_of_zero_velocity": (0.07411700665, 0.07411700665),
        "dynamic_crush": (0.7507041466, 0.07411700665),
        "rebound_velocity": (2.508026188, 0.1129866154),
        "coefficient_of_restitution": (0.1581519404, None),
        "equivalent_square_wave": (167.5005641, None),
        "olc": (286.9527155, 0.09992356851),
        "clip3ms_continuous": (389.8647966, 0.06109461835),
        "clip3ms_cumulative": (442.1255659, None),
        "hic15": (157.3649824, 0.05130385754),
        "hic36": (267.4456387, 0.03866146276),
        "asi": (2.532000277, 0.0593),
    },
    "094": {
        "peak_deceleration": (388.4798142, 0.0662),
        "delta_v": (18.57724935, 0.1135985433),
        "time_of_zero_velocity": (0.0737104503, 0.0737104503),
        "dynamic_crush": (0.7416331769, 0.0737104503),
        "rebound_velocity": (2.71891602, 0.1135985433),
        "coefficient_of_restitution": (0.1714503008, None),
        "equivalent_square_wave": (169.5492758, None),
        "olc": (290.1079282, 0.09935017604),
        "clip3ms_continuous": (391.8954535, 0.0644468663),
        "clip3ms_cumulative": (419.0326597, None),
        "hic15": (141.5500812, 0.05364785119),
        "hic36": (260.7449564, 0.0380084216),
        "asi": (2.530718374, 0.0586),
    },
    "mean": {
        "peak_deceleration": (401.4531712, 0.0631),
        "delta_v": (18.47075735, 0.1133600828),
        "time_of_zero_velocity": (0.07391631291, 0.07391631291),
        "dynamic_crush": (0.7461625276, 0.07391631291),
        "rebound_velocity": (2.612424021, 0.1133600828),
        "coefficient_of_restitution": (0.1647350933, None),
        "equivalent_square_wave": (168.5200789, None),
        "olc": (288.541373, 0.09963653474),
        "clip3ms_continuous": (373.5468847, 0.06409750939),
        "clip3ms_cumulative": (417.2469081, None),
        "hic15": (134.9586793, 0.05429890473),
        "hic36": (222.3826426, 0.03801948339),
        "asi": (2.531079688, 0.059),
    },
}
CFCS = {
    "peak_deceleration": 60,
    "clip3ms_continuous": 180,
    "clip3ms_cumulative": 180,
    "hic15": 1000,
    "hic36": 1000,
    "asi": 180,
}


def read_ev5_header(text: str) -> tuple[float, dict[int, dict[str, object]]]:
    """(impact speed [km/h], INSTRUMENTATION rows by curve number) of an EV5 header."""
    section, speed, rows = None, None, {}
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("-----"):
            section = line.strip("- ").strip()
            continue
        f = [x.strip() for x in line.split("|")]
        if section == "TEST" and speed is None:
            speed = float(f[14])
        elif section == "INSTRUMENTATION":
            rows[int(f[1])] = {
                "unit": f[7],
                "first": int(f[14]),
                "last": int(f[15]),
                "interval": float(f[16]) * 1e-6,
                "description": f[-1],
            }
    assert speed is not None, "no TEST row"
    return speed, rows


@pytest.fixture(scope="module")
def test_10146():
    header = DATA / "v10146.EV5"
    assert header.is_file(), f"NHTSA test 10146 data missing at {DATA} (set CRASHLPM_NHTSA_10146)"
    speed_kmh, rows = read_ev5_header(header.read_text(encoding="latin-1"))
    t, series = None, {}
    for ch in CHANNELS:
        row = rows[int(ch)]
        data = np.loadtxt(DATA / f"v10146.{ch}")
        tc, y = data[:, 0], data[:, 1]
        assert row["unit"] == "G'S"
        assert tc.size == row["last"] - row["first"] + 1
        assert_allclose(tc[0], row["first"] * row["interval"], atol=1e-12)
        assert_allclose(np.diff(tc), row["interval"], rtol=1e-9)
        if t is None:
            t = tc
        np.testing.assert_array_equal(tc, t)
        series[ch] = y * G0
    series["mean"] = np.mean([series[c] for c in CHANNELS], axis=0)  # as service.pulses.service.mean_of
    return {"t": t, "series": series, "v0": speed_kmh / 3.6, "rows": rows}


@pytest.fixture(scope="module")
def results(test_10146):
    t, v0 = test_10146["t"], test_10146["v0"]
    return {label: severity(t, remove_bias(t, a)[0], impact_speed=v0) for label, a in test_10146["series"].items()}


def test_the_record(test_10146):
    t, rows = test_10146["t"], test_10146["rows"]
    assert_close_to_scale(test_10146["v0"], 57.09 / 3.6, rel=SAME, what="impact speed")
    assert t.size == 3500 and t[0] == pytest.approx(-0.05, abs=1e-12) and t[500] == 0.0
    assert rows[93]["description"] == "LEFT REAR SEAT CROSSMEMBER X"
    assert rows[94]["description"] == "RIGHT REAR SEAT CROSSMEMBER X"
    for label in (*CHANNELS, "mean"):  # a quiet pre-impact record: its bias is below 0.5 g
        a = test_10146["series"][label]
        assert abs(remove_bias(t, a)[1]) < 0.5 * G0


#: which named time each pinned time is
PINNED_TIME = {
    "peak_deceleration": "t_peak",
    "delta_v": "t_peak",
    "dynamic_crush": "t_peak",
    "rebound_velocity": "t_peak",
    "olc": "t2",
    "clip3ms_continuous": "t_start",
    "hic15": "t_start",
    "hic36": "t_start",
    "asi": "t_peak",
}


@pytest.mark.parametrize("label", [*CHANNELS, "mean"])
def test_metrics_are_pinned(results, label):
    r = results[label]
    assert list(r.metrics) == list(SEVERITY_KEYS)
    for name, (value, time) in PINS[label].items():
        m = r[name]
        assert_close_to_scale(m.value, value, rel=PINNED, what=f"{label} {name}")
        if name not in PINNED_TIME:
            assert m.times == {}, (label, name)
        else:
            assert m.times[PINNED_TIME[name]] == pytest.approx(time, rel=1e-6), (label, name)
        assert m.cfc == CFCS.get(name, 180), (label, name)


@pytest.mark.parametrize("label", [*CHANNELS, "mean"])
def test_metrics_are_physically_plausible(results, test_10146, label):
    r, v0 = results[label], test_10146["v0"]
    val = {k: m.value for k, m in r.metrics.items()}
    # a 56 km/h full-frontal rigid-barrier test of a mid-size car
    assert 0.5 <= val["dynamic_crush"] <= (0.75 if label == "mean" else 0.8)
    assert 30 <= val["peak_deceleration"] / G0 <= 50
    assert 0.06 <= val["time_of_zero_velocity"] <= 0.09
    assert 0.05 <= val["coefficient_of_restitution"] <= 0.25
    # the velocity ends at the rebound: delta-v is the impact speed plus the rebound speed
    assert_close_to_scale(val["delta_v"], v0 + val["rebound_velocity"], v0, PULSE, what="delta-v")
    assert_close_to_scale(val["coefficient_of_restitution"], val["rebound_velocity"] / v0, rel=SAME, what="COR")
    assert_close_to_scale(val["equivalent_square_wave"], v0**2 / (2 * val["dynamic_crush"]), rel=SAME, what="ESW")
    # a real pulse is peakier than its square wave; the occupant loads in between
    assert val["equivalent_square_wave"] < val["olc"] < val["peak_deceleration"] * 1.2
    assert val["clip3ms_continuous"] <= val["clip3ms_cumulative"]
    assert val["hic15"] < val["hic36"]
    assert 1.9 < val["asi"] < 3.5  # beyond class C, as for any barrier crash at this speed
    assert r["dynamic_crush"].times["t_peak"] == r["time_of_zero_velocity"].value
    # the record ends 0.3 s after contact, past the rebound: the change to the end is below the largest one
    assert 0.9 * val["delta_v"] < val["delta_v_end"] <= val["delta_v"]
    assert r["delta_v_end"].times == {"t_end": pytest.approx(0.3, abs=2e-4)}
    assert r["asi"].extra["method"] == "en1317-2010" and r["asi"].extra["method_choice"] == "auto: uniformly sampled"


def test_the_mean_is_the_mean_of_the_channels(test_10146, results):
    # every step before the metrics is linear: the mean's velocity is the mean of the channels' velocities
    t, v0 = test_10146["t"], test_10146["v0"]
    after = t >= 0
    vel = {}
    for label, a in test_10146["series"].items():
        f = cfc_filter(remove_bias(t, a)[0], 1e-4, 180)
        vel[label] = integrate(t[after], f[after], v0=v0)[0]
    assert_close_to_scale(vel["mean"], (vel["093"] + vel["094"]) / 2, v0, SAME, what="velocity of the mean")
    # the exact minimum of the interpolant against the lowest sample (0.95e-6 apart): not an accuracy
    assert_close_to_scale(results["mean"]["delta_v"].value, v0 - vel["mean"].min(), rel=1e-6, what="delta-v")
