"""The PostgreSQL fixture works: a real server answers, one empty database per test (migrations: tests/storage)."""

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
