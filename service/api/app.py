"""The FastAPI application: lifespan (settings checked, database migrated, models loaded and warmed), routes."""

from __future__ import annotations

from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from service.api import problems
from service.api.codec import state_to_body
from service.api.middleware import BodyLimit
from service.api.routes import router
from service.api.runtime import Runtime
from service.api.version import API_VERSION
from service.control.predictor import Predictor
from service.mpc.episode import EpisodeSpec
from service.mpc.plant import Plant
from service.settings import Settings, load_settings

DESCRIPTION = """Real-time train rescheduling (learning-based MPC). POST the network state every control step;
the answer is the rescheduled window and the decision to apply now. See docs/service.md."""


def create_app(settings: Settings | None = None, predictor: Predictor | None = None) -> FastAPI:
    """The app for ``settings`` (default: the environment). ``predictor`` replaces the bundled ensemble (tests)."""
    settings = settings or load_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        rt = Runtime(settings, predictor=predictor)
        rt.migrate()
        app.state.runtime = rt
        rt.start()
        try:
            yield
        finally:
            rt.close()

    app = FastAPI(title="resched", version=API_VERSION, description=DESCRIPTION, lifespan=lifespan)
    problems.install(app)
    app.include_router(router)
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)

    def openapi():
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
            schema["info"]["x-api-version"] = API_VERSION
            rt = getattr(app.state, "runtime", None)
            if rt is not None:
                spec = EpisodeSpec.draw(rt.network, 0)
                state = Plant(rt.network, rt.expected, spec.s0, spec.depot).state(settings.horizon)
                example = state_to_body(rt.network, state, request_id="example-1", rates=False)
                schema["components"]["schemas"]["RescheduleRequest"]["examples"] = [example]
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]  # FastAPI's documented way to customise the schema
    return app
