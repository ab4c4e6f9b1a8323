"""BodyLimit: 413 problem+json for a declared or a streamed body over the limit; smaller bodies pass untouched."""

from fastapi import FastAPI, Request
from fastapi.testclient import TestClient

from service.api.middleware import BodyLimit
from service.api.problems import MEDIA_TYPE


def _app(limit: int) -> FastAPI:
    app = FastAPI()

    @app.post("/echo")
    async def echo(request: Request):
        return {"bytes": len(await request.body())}

    app.add_middleware(BodyLimit, limit=limit)
    return app


def test_small_body_passes():
    with TestClient(_app(100)) as c:
        assert c.post("/echo", content=b"x" * 100).json() == {"bytes": 100}


def test_declared_length_over_the_limit_is_413():
    with TestClient(_app(100)) as c:
        r = c.post("/echo", content=b"x" * 101)
        assert r.status_code == 413 and r.headers["content-type"] == MEDIA_TYPE
        assert r.json()["type"] == "/problems/too-large" and "100 bytes" in r.json()["detail"]


def test_streamed_body_over_the_limit_is_413():
    def chunks():  # no Content-Length: the limit is counted while the app reads
        for _ in range(5):
            yield b"x" * 50

    with TestClient(_app(100)) as c:
        r = c.post("/echo", content=chunks())
        assert r.status_code == 413 and r.json()["status"] == 413
