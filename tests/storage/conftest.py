"""Storage tests use the shared ``database_url`` fixture of tests/conftest.py (SQLite and PostgreSQL)."""
