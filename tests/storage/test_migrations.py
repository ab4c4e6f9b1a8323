"""Alembic migrations run on SQLite and PostgreSQL, idempotently, and build exactly the ORM's schema."""

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect

from service.storage.database import make_engine
from service.storage.migrate import upgrade
from service.storage.models import Base


def test_migrations_upgrade_to_head_and_match_the_orm(database_url):
    engine = make_engine(database_url)
    try:
        upgrade(engine)
        upgrade(engine)  # idempotent: the migration Job may run again on a migrated database
        tables = set(inspect(engine).get_table_names())
        with engine.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"compare_type": True, "compare_server_default": False})
            diff = compare_metadata(ctx, Base.metadata)
    finally:
        engine.dispose()
    assert {"alembic_version", "requests", "decisions"} <= tables
    assert diff == [], f"migrations and ORM models differ on {engine.dialect.name}: {diff}"
