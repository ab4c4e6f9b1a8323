"""api 1.2: requests in clock times and trip ids. An answer's ISO times and trip ids, sent back as the next
request's history, give the same decision as the seconds form (a whole tiny day, and the Beijing example);
ISO times of another day and wrong trip ids are 422 naming the field."""

import copy
import json
from datetime import date
from pathlib import Path

import numpy as np
import pytest

from lab.simulation.episode import EpisodeSpec, scenario
from lab.simulation.plant import Plant
from service.api.codec import decision_from_body, state_to_body
from service.api.schemas import RescheduleResponse
from tests.api.api_support import HORIZON, make_client, plant_body, wait_ready

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
DAY = date(2026, 12, 16)
KEYS = ("departure", "arrival", "running", "units", "trip", "trip_units", "departure_iso")


def post(client, body, stream):
    r = client.post(
        "/reschedule", content=json.dumps(body | {"stream": stream}), headers={"content-type": "application/json"}
    )
    assert r.status_code == 200, r.text[:500]
    return r.json()


def in_clock_times(body: dict, answer: dict, cols: slice) -> dict:
    """``body`` with its history's times and trip ids taken from ``answer``'s schedule (columns ``cols`` of each
    platform: the services that are this body's history), as ISO times: what an integrator sends back."""
    out = copy.deepcopy(body)
    for ln, sch in zip(out["lines"], answer["schedule"]["lines"]):
        assert ln["line"] == sch["line"]
        ln["departure"] = [row[cols] for row in sch["departure_iso"]]
        ln["arrival"] = [row[cols] for row in sch["arrival_iso"]]
        ln["trip"] = [row[cols] for row in sch["trip"]]
    return out


def in_seconds(body: dict, answer: dict, cols: slice) -> dict:
    out = copy.deepcopy(body)
    for ln, sch in zip(out["lines"], answer["schedule"]["lines"]):
        ln["departure"] = [row[cols] for row in sch["departure"]]
        ln["arrival"] = [row[cols] for row in sch["arrival"]]
    return out


def same_decision(a: dict, b: dict) -> None:
    assert a["status"] == b["status"] == "ok"
    for la, lb in zip(a["decision"]["lines"], b["decision"]["lines"]):
        assert {k: la[k] for k in KEYS} == {k: lb[k] for k in KEYS}
    assert a["schedule"]["lines"] == b["schedule"]["lines"]
    assert a["objective"] == pytest.approx(b["objective"], rel=1e-12)


@pytest.fixture
def tiny_client(tmp_path, database_url):
    with make_client(tmp_path, database_url) as c:
        wait_ready(c)
        yield c


def test_a_whole_tiny_day_round_trips_through_clock_times_and_trip_ids(tiny_client, tiny):
    """Each step, the plant's state in seconds (stream sec) and the same state whose history is the previous
    answer's ISO times and trip ids (stream iso): the same decision, which the plant applies."""
    spec = EpisodeSpec.draw(tiny, 0)
    first = max(int(ln.window_shift.max()) for ln in tiny.lines)
    plant = Plant(tiny, scenario(tiny, spec)[0], first, spec.depot)
    last = tiny.timetable.services - tiny.episodes["end_margin"] - HORIZON  # as tests/mpc/test_physical.py
    previous, compared = None, 0
    while plant.s0 <= last:
        body = state_to_body(tiny, plant.state(HORIZON), service_day=DAY)
        by_seconds = post(tiny_client, body, "sec")
        if previous is not None and plant.s0 >= first + 2:  # from the third step the history is all answered
            iso = in_clock_times(body, previous, slice(1, 3))
            assert all(isinstance(t, str) for ln in iso["lines"] for row in ln["departure"] for t in row)
            sent = np.concatenate([np.ravel(ln["departure"]) for ln in body["lines"]])
            got = np.concatenate([np.ravel(ln["departure"]) for ln in in_seconds(body, previous, slice(1, 3))["lines"]])
            np.testing.assert_allclose(got, sent, rtol=0, atol=1e-9)  # the answer's times are the plant's history
            same_decision(post(tiny_client, iso, "iso"), by_seconds)
            compared += 1
        plant.apply(decision_from_body(tiny, by_seconds))
        previous = by_seconds
    assert compared > 60, compared


def test_clock_times_and_seconds_may_mix_and_planned_arrivals_too(tiny_client, tiny):
    body = plant_body(tiny, service_day=DAY)
    answer = post(tiny_client, body, "a")
    mixed = copy.deepcopy(body)
    ln = mixed["lines"][0]
    clock = tiny.clock
    ln["departure"][0][1] = clock.iso(DAY, [ln["departure"][0][1]], unit="ms")[0]
    ln["planned_arrival"] = [clock.iso(DAY, row, unit="ms") for row in ln["planned_arrival"]]
    ln["trip"] = [[None, t[1]] for t in answer["schedule"]["lines"][0]["trip"]]
    again = post(tiny_client, mixed, "b")
    RescheduleResponse.model_validate(again)
    assert again["status"] == "ok"
    # Z and other offsets name the same instants
    utc = copy.deepcopy(body)
    utc["lines"][0]["departure"] = [
        [
            clock.instant(DAY, t)
            .astimezone(__import__("datetime").timezone.utc)
            .isoformat(timespec="microseconds")
            .replace("+00:00", "Z")
            for t in row
        ]
        for row in body["lines"][0]["departure"]
    ]
    assert post(tiny_client, utc, "c")["decision"] == post(tiny_client, body, "d")["decision"]


def _refused(client, body, field):
    r = client.post("/reschedule", json=body)
    assert r.status_code == 422 and r.headers["content-type"].startswith("application/problem+json"), r.text
    fields = [e["field"] for e in r.json()["errors"]]
    assert field in fields, fields
    return r.json()


def test_a_wrong_trip_id_is_422_naming_it(tiny_client, tiny):
    body = plant_body(tiny, service_day=DAY)
    answer = post(tiny_client, body, "t")
    bad = copy.deepcopy(body)
    trips = [row[0:2] for row in answer["schedule"]["lines"][0]["trip"]]
    trips[3] = [trips[3][1], trips[3][0]]  # the two history runs swapped at platform 3
    bad["lines"][0]["trip"] = trips
    p = _refused(tiny_client, bad, "lines[0] (T1).trip[3][0]")
    assert trips[3][1] in p["detail"] and p["type"] == "/problems/invalid-state"
    bad["lines"][0]["trip"] = [["T1-0001", "T1-0002"]]  # one row for eight platforms
    _refused(tiny_client, bad, "lines[0] (T1).trip")
    bad["lines"][0]["trip"] = [["nonsense", None]] * tiny.lines[0].platforms
    _refused(tiny_client, bad, "lines[0] (T1).trip[0][0]")


@pytest.mark.parametrize("value", ["2026-12-16T06:00:00", "06:00:00+08:00", "2026-12-16T25:00:00+08:00", "35", True])
def test_times_that_are_neither_form_are_422(tiny_client, tiny, value):
    body = plant_body(tiny, service_day=DAY)
    body["lines"][0]["departure"][3][1] = value
    p = _refused(tiny_client, body, "lines[0] (T1).departure[3][1]")
    assert p["type"] == "/problems/invalid-request"


def test_iso_times_of_another_day_are_422_naming_the_field(tiny_client, tiny):
    body = plant_body(tiny, service_day=DAY)
    t = body["lines"][0]["departure"][2][0]
    body["lines"][0]["departure"][2][0] = tiny.clock.iso(date(2026, 12, 1), [t], unit="ms")[0]  # 15 days before
    p = _refused(tiny_client, body, "lines[0] (T1).departure[2][0]")
    assert "service_day" in p["detail"]


@pytest.mark.slow
def test_the_beijing_example_round_trips_through_clock_times_and_trip_ids(tmp_path):
    """The shipped state, answered; its history as that answer gives it back (seconds and ISO times to the
    millisecond, with the trip ids) in both forms: the same decision."""
    with make_client(
        tmp_path,
        f"sqlite:///{tmp_path / 'b.sqlite'}",
        case="beijing",
        horizon=40,
        models_dir=tmp_path / "no-models",
        budget_s=30.0,
        milp_fallback_s=10.0,
        polish_s=0.0,  # the ladder's plan as it is: a polish bounded by wall time could answer the two forms apart
    ) as c:
        wait_ready(c, timeout=300)
        body = json.loads((EXAMPLES / "reschedule-request.json").read_text()) | {"service_day": DAY.isoformat()}
        body.pop("request_id", None)
        answer = post(c, body, "first")
        seconds = in_seconds(body, answer, slice(0, 2))
        iso = in_clock_times(body, answer, slice(0, 2))
        same_decision(post(c, iso, "iso"), post(c, seconds, "sec"))
