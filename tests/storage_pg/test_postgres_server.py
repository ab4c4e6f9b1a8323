"""The PostgreSQL fixture works: a real server answers, and the service's migrations run on it."""

import pytest


def test_select_one(postgres_url):
    psycopg = pytest.importorskip("psycopg", reason="psycopg missing: pip install '.[postgres]'")
    dsn = postgres_url.replace("postgresql+psycopg://", "postgresql://", 1)
    with psycopg.connect(dsn, connect_timeout=10) as conn:
        assert conn.execute("SELECT 1").fetchone() == (1,)
        version = conn.execute("SHOW server_version_num").fetchone()[0]
    assert int(version) >= 150000


def test_each_test_gets_an_empty_database(postgres_url):
    psycopg = pytest.importorskip("psycopg", reason="psycopg missing: pip install '.[postgres]'")
    dsn = postgres_url.replace("postgresql+psycopg://", "postgresql://", 1)
    with psycopg.connect(dsn, connect_timeout=10) as conn:
        tables = conn.execute("SELECT count(*) FROM information_schema.tables WHERE table_schema = 'public'")
        assert tables.fetchone() == (0,)


def test_sqlalchemy_url(postgres_url):
    pytest.importorskip("psycopg", reason="psycopg missing: pip install '.[postgres]'")
    from sqlalchemy import create_engine, text

    engine = create_engine(postgres_url)
    try:
        with engine.connect() as conn:
            assert conn.execute(text("SELECT 1")).scalar_one() == 1
    finally:
        engine.dispose()


def test_service_migrations_upgrade_to_head(postgres_url):
    """`resched db upgrade` on PostgreSQL: Alembic runs to head and creates the service's tables."""
    pytest.importorskip("psycopg", reason="psycopg missing: pip install '.[postgres]'")
    try:
        from service.storage.database import make_engine
        from service.storage.migrate import upgrade
    except ImportError as exc:
        pytest.skip(f"service.storage not importable yet: {exc}")
    from sqlalchemy import inspect

    engine = make_engine(postgres_url)
    try:
        upgrade(engine)
        upgrade(engine)  # idempotent: the migration Job may run again on a migrated database
        tables = set(inspect(engine).get_table_names())
    finally:
        engine.dispose()
    assert "alembic_version" in tables
    assert len(tables) > 1, tables


def test_migrated_schema_matches_the_orm(postgres_url):
    """On PostgreSQL, the schema Alembic builds is the one the ORM models declare (autogenerate finds nothing)."""
    pytest.importorskip("psycopg", reason="psycopg missing: pip install '.[postgres]'")
    try:
        from service.storage.database import make_engine
        from service.storage.migrate import upgrade
        from service.storage.models import Base
    except ImportError as exc:
        pytest.skip(f"service.storage not importable yet: {exc}")
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    engine = make_engine(postgres_url)
    try:
        upgrade(engine)
        with engine.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"compare_type": True, "compare_server_default": False})
            diff = compare_metadata(ctx, Base.metadata)
    finally:
        engine.dispose()
    assert diff == [], f"migrations and ORM models differ on PostgreSQL: {diff}"
