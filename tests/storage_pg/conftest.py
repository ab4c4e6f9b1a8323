"""PostgreSQL fixtures ``postgres_server`` and ``postgres_url`` live in :mod:`tests.storage_pg.pg_server` and are
registered for the whole suite by tests/conftest.py."""
