"""Schema migrations: Alembic, scripts inside the package so an installed service can migrate itself."""

from __future__ import annotations

from pathlib import Path

from alembic import command
from alembic.config import Config
from sqlalchemy.engine import Engine

from service.storage.database import StorageError

SCRIPTS = Path(__file__).with_name("migrations")


def alembic_config(engine: Engine) -> Config:
    cfg = Config()
    cfg.set_main_option("script_location", str(SCRIPTS))
    cfg.set_main_option("sqlalchemy.url", engine.url.render_as_string(hide_password=False).replace("%", "%%"))
    cfg.attributes["engine"] = engine
    return cfg


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Migrate the database of ``engine`` to ``revision``; failures become :class:`StorageError`."""
    try:
        command.upgrade(alembic_config(engine), revision)
    except Exception as exc:
        raise StorageError(f"database migration to {revision} failed on {engine.url!r}: {exc}") from exc
