"""Storage tests use the shared ``database_url`` fixture of tests/conftest.py (SQLite and PostgreSQL)."""

import pytest

from service.storage.database import make_engine, sessions
from service.storage.migrate import upgrade
from service.storage.repository import Repository


@pytest.fixture
def repo(database_url):
    """A repository on a migrated database of each kind."""
    engine = make_engine(database_url)
    upgrade(engine)
    yield Repository(sessions(engine))
    engine.dispose()
