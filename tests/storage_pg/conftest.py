"""PostgreSQL fixtures: ``postgres_server`` (one throwaway server per session) and ``postgres_url`` (a fresh
database per test). Implementation and reuse notes in :mod:`tests.storage_pg.pg_server`."""

from tests.storage_pg.pg_server import postgres_server, postgres_url  # noqa: F401  (pytest fixtures)
