import copy
import json
import time

import numpy as np
import pytest

from lab.simulation.episode import EpisodeSpec, scenario
from lab.simulation.plant import Plant
from service.api.codec import decision_from_body, integers_from_body, state_to_body
from service.api.version import API_VERSION
from service.control.fallback import initial_plan, shifted_plan
from tests.api.api_support import HORIZON, KEY, make_client, plant_body, wait_ready
from tests.control.control_support import FixedPredictor

PROBLEM = "application/problem+json"


def post(client, body, params=None, **kw):
    return client.post(
        "/reschedule", content=json.dumps(body), params=params, headers={"content-type": "application/json"} | kw
    )


def test_reschedule_answers_a_plant_state(client, tiny):
    r = post(client, plant_body(tiny))
    assert r.status_code == 200, r.text
    b = r.json()
    assert b["api_version"] == API_VERSION and b["status"] == "ok" and b["reason"] is None
    # no ensemble: the fallback ladder's shifted plan, or a demand-built plan the scan found cheaper than it
    assert b["provenance"]["source"].startswith("fallback:") and b["provenance"]["source"] != "fallback:milp"
    assert b["provenance"]["ensemble_size"] == 0
    assert set(b["timings"]) == {
        "queue",
        "convert",
        "validate",
        "assemble",
        "reduce",
        "infer",
        "solve",
        "persist",
        "total",
    }
    P = tiny.lines[0].platforms
    line = b["schedule"]["lines"][0]
    assert np.shape(line["departure"]) == (P, HORIZON) and np.shape(line["departure_iso"]) == (P, HORIZON)
    dec = b["decision"]["lines"][0]
    np.testing.assert_allclose(dec["departure"], np.asarray(line["departure"])[:, 2])
    stored = client.get(f"/schedules/{b['schedule_id']}")
    assert stored.status_code == 200 and stored.json()["decision"] == b["decision"]
    svg = client.get(f"/schedules/{b['schedule_id']}/diagram.svg")
    assert svg.status_code == 200 and svg.headers["content-type"].startswith("image/svg+xml")
    assert svg.text.startswith("<svg") and "polyline" in svg.text


def test_forecast_rates_are_optional(client, tiny):
    r = post(client, plant_body(tiny, rates=False))
    assert r.status_code == 200 and r.json()["status"] == "ok"


def test_infeasible_state_is_a_200_with_the_reason(client, tiny):
    body = plant_body(tiny)
    # a terminal coupling the window cannot meet: far too late (far too early contradicts the history: a 422)
    body["lines"][0]["planned_arrival"] = (np.asarray(body["lines"][0]["planned_arrival"]) + 5000).tolist()
    r = post(client, body)
    assert r.status_code == 200
    b = r.json()
    assert b["status"] == "infeasible" and b["reason"] and b["decision"] is None and b["schedule"] is None
    assert client.get(f"/schedules/{b['schedule_id']}").json()["status"] == "infeasible"


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda ln: ln["departure"][3].__setitem__(1, -1.0), "lines[0] (T1).departure[3][1]"),
        (lambda ln: ln["boarded"][2].__setitem__(0, -5.0), "lines[0] (T1).boarded[2][0]"),
        (lambda ln: ln["waiting"].pop(), "lines[0] (T1).waiting"),
        (
            lambda ln: ln["departure"].__setitem__(1, [ln["departure"][1][1], ln["departure"][1][0]]),
            "lines[0] (T1).departure[1]",
        ),
        (lambda ln: ln["units"][0].__setitem__(0, 9), "lines[0] (T1).units[0][0]"),
        (lambda ln: ln["rates"][4].pop(), "lines[0] (T1).rates[4]"),
        (lambda ln: ln.__setitem__("line", "XX"), "lines[0] (XX).line"),
        (lambda ln: ln.__setitem__("depot", -100), "lines[0] (T1).depot"),
        (lambda ln: ln.__setitem__("extra", 1), "lines[0] (T1).extra"),
    ],
)
def test_bad_state_is_422_naming_line_field_index(client, tiny, mutate, field):
    body = plant_body(tiny)
    mutate(body["lines"][0])
    r = post(client, body)
    assert r.status_code == 422 and r.headers["content-type"] == PROBLEM
    p = r.json()
    assert p["type"] in ("/problems/invalid-request", "/problems/invalid-state") and p["status"] == 422
    assert any(e["field"] == field for e in p["errors"]), p["errors"]


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_numbers_are_refused(client, tiny, literal):
    text = json.dumps(plant_body(tiny)).replace("[", f"[{literal}, ", 1)  # a NaN element in "lines"
    body = plant_body(tiny)
    raw = json.dumps(body)
    first = json.dumps(body["lines"][0]["waiting"][0])
    raw = raw.replace(f'"waiting": [{first}', f'"waiting": [{literal}', 1)
    for content in (raw, text):
        r = client.post("/reschedule", content=content, headers={"content-type": "application/json"})
        assert r.status_code == 422 and r.headers["content-type"] == PROBLEM


def test_not_json_and_wrong_horizon(client, tiny):
    r = client.post("/reschedule", content=b"{not json", headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["type"] == "/problems/invalid-request"
    body = plant_body(tiny)
    body["horizon"] = HORIZON + 1
    r = post(client, body)
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "horizon"


def test_idempotency(client, tiny):
    body = plant_body(tiny, request_id="step-1")
    a = post(client, body).json()
    b = post(client, body)
    assert b.status_code == 200 and b.json()["schedule_id"] == a["schedule_id"] and b.json()["replayed"]
    other = copy.deepcopy(body)
    other["lines"][0]["waiting"][0] += 1
    c = post(client, other)
    assert c.status_code == 409 and c.json()["type"] == "/problems/request-id-conflict"


def test_api_key(keyed_client, tiny):
    body = plant_body(tiny)
    assert post(keyed_client, body).status_code == 401
    r = post(keyed_client, body, **{"x-api-key": "wrong"})
    assert r.status_code == 401 and r.json()["type"] == "/problems/unauthorized"
    ok = post(keyed_client, body, **{"x-api-key": KEY})
    assert ok.status_code == 200
    assert post(keyed_client, body, authorization=f"Bearer {KEY}").status_code == 200
    sid = ok.json()["schedule_id"]
    for path in ("/network", "/models", f"/schedules/{sid}", f"/schedules/{sid}/diagram.svg", "/openapi.json", "/docs"):
        assert keyed_client.get(path).status_code == 401, f"{path} open without the key"
        assert keyed_client.get(path, headers={"x-api-key": KEY}).status_code == 200, path
    for path in ("/healthz", "/readyz", "/metrics"):  # probes and scrapers carry no key
        assert keyed_client.get(path).status_code == 200, path


def test_reads_can_be_opened(tmp_path, database_url):
    with make_client(tmp_path, database_url, api_key=KEY, protect_reads=False) as c:
        wait_ready(c)
        assert c.get("/network").status_code == 200 and c.get("/openapi.json").status_code == 200


def test_models_shows_no_absolute_path(client):
    text = client.get("/models").text
    body = client.get("/models").json()
    assert body["models_dir"] == "no-models" and "no-models" in body["reason"]
    assert str(client.app.state.runtime.settings.models_dir) not in text and "/tmp" not in text


def test_body_limit(tmp_path, database_url, tiny):
    with make_client(tmp_path, database_url, max_body_bytes=2048) as c:
        wait_ready(c)
        r = post(c, plant_body(tiny))
        assert r.status_code == 413 and r.headers["content-type"] == PROBLEM
        assert r.json()["type"] == "/problems/too-large"


def test_overload_is_429(client, tiny):
    rt = client.app.state.runtime
    adm = rt.admission
    adm.running, adm.queue_size = adm.workers, 0  # every worker busy and no room to wait
    try:
        r = post(client, plant_body(tiny))
    finally:
        adm.running, adm.queue_size = 0, rt.settings.queue_size
    assert r.status_code == 429 and r.json()["type"] == "/problems/overloaded" and "retry-after" in r.headers
    assert r.json()["reason"] == "queue_full"


def test_reference_endpoints(client, tiny):
    n = client.get("/network").json()
    assert n["horizon"] == HORIZON and n["lines"][0]["shapes"]["rates"] == [tiny.lines[0].platforms, HORIZON + 1]
    m = client.get("/models").json()
    assert m["empty"] and m["size"] == 0 and m["state"] == "ready" and m["version"] == "none"
    assert client.get("/healthz").json()["status"] == "alive"
    assert client.get("/readyz").json()["ready"] is True
    r = client.get("/schedules/" + "0" * 32)
    assert r.status_code == 404 and r.headers["content-type"] == PROBLEM
    assert client.get("/schedules/not-an-id").status_code == 404
    assert client.get("/nowhere").json()["type"] == "/problems/not-found"


def test_openapi_has_version_descriptions_and_a_working_example(client):
    spec = client.get("/openapi.json").json()
    assert spec["info"]["version"] == API_VERSION
    line = spec["components"]["schemas"]["LineStateIn"]["properties"]
    assert "axes [P, 2]" in line["departure"]["description"] and "pax/s" in line["rates"]["description"]
    seconds, clock = spec["components"]["schemas"]["RescheduleRequest"]["examples"]
    r = post(client, seconds)
    assert r.status_code == 200 and r.json()["status"] == "ok"
    # the same state in clock times and trip ids (api 1.2): the same decision
    assert isinstance(clock["lines"][0]["departure"][0][0], str) and clock["lines"][0]["trip"][0][0].startswith("T1-")
    c = post(client, clock | {"stream": "clock"})
    assert c.status_code == 200, c.text
    by = lambda b: [(ln["trip"], ln["units"]) for ln in b["decision"]["lines"]]  # noqa: E731
    assert by(c.json()) == by(r.json())


def test_not_ready_before_models_load(tmp_path, database_url, tiny):
    with make_client(tmp_path, database_url, warm_delay_s=30) as c:
        r = c.get("/readyz")
        assert r.status_code == 503 and r.json()["ready"] is False and r.json()["models"] == "loading"
        p = post(c, plant_body(tiny))
        assert p.status_code == 503 and p.json()["type"] == "/problems/not-ready"


def test_shadow_check_stores_and_exports_the_gap(tmp_path, database_url, tiny):
    import time

    from service.observability import metrics

    with make_client(tmp_path, database_url, shadow_milp=True, shadow_time_limit_s=5) as c:
        wait_ready(c)
        ans = post(c, plant_body(tiny)).json()
        repo = c.app.state.runtime.repo
        for _ in range(200):
            shadow = repo.shadow(ans["schedule_id"])
            if shadow and shadow[1] is not None:
                break
            time.sleep(0.02)
        objective, gap = shadow
        assert objective is not None and objective <= ans["objective"] + 1e-6
        assert gap == pytest.approx((ans["objective"] - objective) / abs(objective))
        assert metrics.shadow_gap_last._value.get() == pytest.approx(gap)


def test_a_broken_ensemble_fails_readiness_and_says_why(tmp_path, database_url, tiny):
    pytest.importorskip("service.inference.ensemble")
    models = tmp_path / "broken-models"
    models.mkdir()
    (models / "manifest.json").write_text("{not json")
    with make_client(tmp_path, database_url, models_dir=models) as c:
        for _ in range(500):
            if c.get("/models").json()["state"] == "failed":
                break
            time.sleep(0.02)
        m = c.get("/models").json()
        assert m["state"] == "failed" and "manifest.json" in m["error"]
        r = c.get("/readyz")
        assert r.status_code == 503 and r.json()["models"] == "failed"
        assert post(c, plant_body(tiny)).json()["type"] == "/problems/not-ready"


def test_previous_plan_survives_a_restart(tmp_path, database_url, tiny):
    """Fallback (a) shifts the previous answer: after a restart the last stored decision is that answer."""
    spec = EpisodeSpec.draw(tiny, 2)
    plant = Plant(tiny, scenario(tiny, spec)[0], spec.s0, spec.depot)
    with make_client(tmp_path, database_url, predictor=FixedPredictor(tiny, [1])) as c:
        wait_ready(c)
        first = post(c, state_to_body(tiny, plant.state(HORIZON)), {"internals": "true"}).json()
    assert first["provenance"]["source"] == "network:0"
    plant.apply(decision_from_body(tiny, first))
    expected = shifted_plan(tiny, integers_from_body(tiny, first), HORIZON)
    assert not same_plan(expected, initial_plan(tiny, HORIZON))  # else a restored plan looks like none
    with make_client(tmp_path, database_url) as c:  # no ensemble now: straight to the fallback ladder
        wait_ready(c)
        second = post(c, state_to_body(tiny, plant.state(HORIZON)), {"internals": "true"}).json()
    assert second["s0"] == first["s0"] + 1 and second["provenance"]["source"] == "fallback:shift"
    assert same_plan(integers_from_body(tiny, second), expected)


def same_plan(a, b) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a.units + a.order, b.units + b.order))


def test_an_http_400_on_reschedule_is_a_counted_problem():
    """A request Starlette itself refuses with 400 (today's bodies that cannot be read are 422 invalid-request,
    see test_contract) is answered as problem+json and counted as outcome ``bad_request``."""
    import asyncio

    from starlette.exceptions import HTTPException
    from starlette.requests import Request

    from service.api import problems
    from service.observability import metrics

    request = Request(
        {"type": "http", "method": "POST", "path": "/reschedule", "headers": [], "query_string": b"", "state": {}}
    )
    before = metrics.requests_total.labels("bad_request")._value.get()
    r = asyncio.run(problems._http(request, HTTPException(400, "malformed")))
    assert r.status_code == 400 and r.media_type == PROBLEM
    assert json.loads(r.body)["type"] == "/problems/bad-request"
    assert metrics.requests_total.labels("bad_request")._value.get() == before + 1
