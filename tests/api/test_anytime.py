"""The quality block and the dispatch stream through the API: schema, answer, stored decision, restart, metrics."""

import json

import numpy as np
from sqlalchemy import create_engine, text

from lab.simulation.episode import EpisodeSpec, scenario
from lab.simulation.plant import Plant
from service.api.codec import decision_from_body, integers_from_body, state_to_body
from service.control.fallback import shifted_plan
from tests.api.api_support import HORIZON, make_client, plant_body, wait_ready
from tests.control.control_support import FixedPredictor


def post(client, body, params=None, **headers):
    return client.post(
        "/reschedule", params=params, content=json.dumps(body), headers={"content-type": "application/json"} | headers
    )


def test_quality_and_stream_are_in_the_openapi_schema(client):
    spec = client.get("/openapi.json").json()
    schemas = spec["components"]["schemas"]
    quality = schemas["QualityOut"]["properties"]
    assert {"objective", "bound", "certified_gap_pct", "bound_source", "extended"} <= set(quality)
    assert "quality" in schemas["RescheduleResponse"]["properties"]
    assert "polish" in schemas["Provenance"]["properties"]
    assert {"outcome", "time_s", "improvement", "improvement_pct", "descent_moves", "descent_improvement"} <= set(
        schemas["PolishOut"]["properties"]
    )
    assert "stream" in schemas["RescheduleRequest"]["properties"]
    params = spec["paths"]["/reschedule"]["post"]["parameters"]
    assert any(p["name"].lower() == "x-resched-stream" and p["in"] == "header" for p in params)


def test_the_answer_and_the_stored_decision_carry_the_certified_quality(tmp_path, database_url, tiny):
    with make_client(
        tmp_path,
        database_url,
        predictor=FixedPredictor(tiny, [3]),
        polish_s=5.0,
        own_plans=False,
        polish_mip_gap=1e-9,
        polish_descent_share=0.0,
    ) as c:  # the MILP polish alone
        wait_ready(c)
        before = sample(c.get("/metrics").text, 'resched_polish_total{outcome="improved"}')
        b = post(c, plant_body(tiny, 1)).json()
        metrics = c.get("/metrics").text
        stored = c.get(f"/schedules/{b['schedule_id']}").json()
    q = b["quality"]
    assert b["status"] == "ok" and b["stream"] == "default"
    assert q["objective"] == b["objective"] and q["bound"] <= q["objective"]
    assert q["certified_gap_pct"] == (q["objective"] - q["bound"]) / q["objective"] * 100
    assert q["bound_source"] in ("milp", "lp_relaxation")
    polish = b["provenance"]["polish"]
    assert polish["outcome"] == "improved" and b["provenance"]["source"] == "network:0+polish"
    assert polish["improvement"] > 0 and b["provenance"]["rank"] == 0
    assert stored["quality"] == q
    assert sample(metrics, 'resched_polish_total{outcome="improved"}') == before + 1
    assert "resched_certified_gap_ratio_bucket" in metrics
    engine = create_engine(database_url)
    try:
        with engine.connect() as conn:
            row = conn.execute(text("SELECT stream, bound, certified_gap_pct FROM decisions")).one()
    finally:
        engine.dispose()
    assert row[0] == "default" and row[1] == q["bound"] and row[2] == q["certified_gap_pct"]


def test_polish_off_still_certifies(tmp_path, database_url, tiny):
    with make_client(tmp_path, database_url, predictor=FixedPredictor(tiny, [3]), polish_s=0.0) as c:
        wait_ready(c)
        b = post(c, plant_body(tiny, 1)).json()
    assert b["provenance"]["source"] == "network:0" and b["provenance"]["polish"]["outcome"] == "skipped"
    assert b["quality"]["bound_source"] == "lp_relaxation" and b["quality"]["certified_gap_pct"] >= 0


def test_the_stream_comes_from_the_body_or_the_header(client, tiny):
    assert post(client, plant_body(tiny) | {"stream": "line-a"}).json()["stream"] == "line-a"
    assert post(client, plant_body(tiny, 1), **{"X-Resched-Stream": "line-b"}).json()["stream"] == "line-b"
    r = post(client, plant_body(tiny) | {"stream": "line-a"}, **{"X-Resched-Stream": "line-b"})
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "stream"
    assert post(client, plant_body(tiny), **{"X-Resched-Stream": "no spaces"}).status_code == 422
    assert post(client, plant_body(tiny) | {"stream": "x" * 65}).status_code == 422


def test_each_stream_restores_its_own_previous_plan(tmp_path, database_url, tiny):
    """After a restart without an ensemble, fallback (a) of each stream shifts that stream's last answer."""
    plants = {}
    for stream, seed in (("a", 2), ("b", 3)):
        spec = EpisodeSpec.draw(tiny, seed)
        plants[stream] = Plant(tiny, scenario(tiny, spec)[0], spec.s0, spec.depot)
    assert plants["a"].s0 != plants["b"].s0
    first = {}
    units = {plants["a"].s0: 1, plants["b"].s0: 2}  # a different plan per stream, so a mix-up shows
    with make_client(tmp_path, database_url, predictor=ByS0(tiny, units), polish_s=0.0) as c:
        wait_ready(c)
        for stream, plant in plants.items():
            first[stream] = post(
                c, state_to_body(tiny, plant.state(HORIZON)) | {"stream": stream}, {"internals": "true"}
            ).json()
    expected = {}
    for stream, plant in plants.items():
        plant.apply(decision_from_body(tiny, first[stream]))
        expected[stream] = shifted_plan(tiny, integers_from_body(tiny, first[stream]), HORIZON)
    assert not same_plan(expected["a"], expected["b"])  # else a mix-up would pass
    # no ensemble now: straight to the fallback ladder (polish off: the shifted plan answers as it is)
    with make_client(tmp_path, database_url, polish_s=0.0) as c:
        wait_ready(c)
        for stream in ("b", "a"):
            second = post(
                c, state_to_body(tiny, plants[stream].state(HORIZON)) | {"stream": stream}, {"internals": "true"}
            ).json()
            assert second["provenance"]["source"] == "fallback:shift" and second["stream"] == stream
            assert same_plan(integers_from_body(tiny, second), expected[stream])


class ByS0(FixedPredictor):
    """Predicts keep_order at the composition given for the state's s0 (and its successor)."""

    def __init__(self, network, units: dict[int, int]):
        super().__init__(network, [])
        self.by_s0 = {s0: FixedPredictor(network, [u]).candidates for s0, u in units.items()}

    def __len__(self):
        return 1

    def predict(self, state):
        return list(self.by_s0[state.s0])


def sample(exposition: str, series: str) -> float:
    """The value of one series in a Prometheus text exposition (the registry is per process: compare deltas)."""
    return next(float(line.rsplit(" ", 1)[1]) for line in exposition.splitlines() if line.startswith(series + " "))


def same_plan(a, b) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a.units + a.order, b.units + b.order))
