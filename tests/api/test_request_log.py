"""One log line per request with the fields an operator searches by; text and JSON formats."""

import io
import json
import logging

from service.observability.logs import configure
from tests.api.api_support import plant_body


def test_one_line_per_reschedule_with_its_fields(client, tiny, caplog):
    with caplog.at_level(logging.INFO, logger="resched.request"):
        r = client.post("/reschedule", json=plant_body(tiny, request_id="log-1"))
        bad = client.post("/reschedule", json={"s0": "x"})
    assert r.status_code == 200 and bad.status_code == 422
    lines = [rec for rec in caplog.records if rec.name == "resched.request" and "/reschedule" in rec.getMessage()]
    assert len(lines) == 2
    ok, invalid = (rec.fields for rec in lines)
    assert ok["request_id"] == "log-1" and ok["schedule_id"] == r.json()["schedule_id"]
    assert ok["stream"] == "default" and ok["source"] == r.json()["provenance"]["source"] and ok["outcome"] == "ok"
    assert ok["status"] == 200 and ok["latency_ms"] > 0
    assert invalid["outcome"] == "invalid" and invalid["status"] == 422


def test_json_format_is_one_object_per_line():
    out = io.StringIO()
    handler = configure("json", "info", stream=out)
    try:
        logging.getLogger("resched.request").info("POST /reschedule", extra={"fields": {"request_id": "a b"}})
        logging.getLogger("resched.storage").warning("slow commit")
    finally:
        logging.getLogger().removeHandler(handler)
    first, second = (json.loads(line) for line in out.getvalue().splitlines())
    assert first["message"] == "POST /reschedule" and first["request_id"] == "a b" and first["level"] == "INFO"
    assert second["logger"] == "resched.storage" and second["level"] == "WARNING"


def test_text_format_appends_fields():
    out = io.StringIO()
    handler = configure("text", "info", stream=out)
    try:
        logging.getLogger("resched.request").info("GET /models", extra={"fields": {"status": 200, "id": None}})
    finally:
        logging.getLogger().removeHandler(handler)
    assert out.getvalue().rstrip().endswith("INFO resched.request GET /models status=200 id=-")


def test_stream_header_is_logged(client, tiny, caplog):
    with caplog.at_level(logging.INFO, logger="resched.request"):
        client.post("/reschedule", json=plant_body(tiny), headers={"x-resched-stream": "line-8"})
    (rec,) = [r for r in caplog.records if r.name == "resched.request" and "/reschedule" in r.getMessage()]
    assert rec.fields["stream"] == "line-8"


def test_a_304_logs_at_debug(client, caplog):
    etag = client.get("/console").headers["etag"]
    with caplog.at_level(logging.DEBUG, logger="resched.request"):
        caplog.clear()
        assert client.get("/console", headers={"if-none-match": etag}).status_code == 304
        assert client.get("/console").status_code == 200
    levels = [rec.levelno for rec in caplog.records if rec.name == "resched.request"]
    assert levels == [logging.DEBUG, logging.INFO]
