"""Problem details: one stable type per error, RFC 9457 members, field paths with line codes, the error tree."""

from fastapi import FastAPI
from fastapi.testclient import TestClient
from pydantic import BaseModel

from service.api import problems
from service.api.problems import MEDIA_TYPE, ProblemError, _loc, problem_body
from service.errors import ReschedError


def test_problem_body_members():
    b = problem_body(422, "invalid-state", "Title", "detail", "/reschedule", errors=[])
    assert b["type"] == "/problems/invalid-state" and b["status"] == 422 and b["instance"] == "/reschedule"
    assert b["errors"] == [] and "api_version" in b


def test_location_names_the_line_code():
    body = {"lines": [{"line": "LC"}, {"line": "L13"}]}
    assert _loc(("body", "lines", 1, "units", 3, 1), body) == "lines[1] (L13).units[3][1]"
    assert _loc(("body", "s0"), body) == "s0" and _loc(("body",), body) == "body"


def test_problem_error_is_part_of_the_tree():
    assert issubclass(ProblemError, ReschedError)


def test_handlers_answer_problem_json():
    app = FastAPI()
    problems.install(app)

    class Body(BaseModel):
        n: int

    @app.post("/reschedule")
    def post(body: Body):
        raise ProblemError(409, "request-id-conflict", "conflict", "used", "conflict", {"X-Why": "test"}, extra=1)

    @app.get("/boom")
    def boom():
        raise RuntimeError("internal detail")

    with TestClient(app, raise_server_exceptions=False) as c:
        r = c.post("/reschedule", json={"n": 1})
        assert r.status_code == 409 and r.headers["content-type"] == MEDIA_TYPE and r.headers["x-why"] == "test"
        assert r.json()["type"] == "/problems/request-id-conflict" and r.json()["extra"] == 1
        r = c.post("/reschedule", json={"n": "x"})
        assert r.status_code == 422 and r.json()["errors"][0]["field"] == "n"
        r = c.get("/nowhere")
        assert r.status_code == 404 and r.json()["type"] == "/problems/not-found"
        r = c.get("/boom")
        assert r.status_code == 500 and "internal detail" not in r.text
