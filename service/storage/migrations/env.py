"""Alembic environment: runs on the engine handed in by service.storage.migrate (or the configured URL)."""

from alembic import context
from sqlalchemy import create_engine

from service.storage.models import Base

config = context.config
engine = config.attributes.get("engine") or create_engine(config.get_main_option("sqlalchemy.url") or "")

with engine.connect() as connection:
    context.configure(connection=connection, target_metadata=Base.metadata, render_as_batch=True)
    with context.begin_transaction():
        context.run_migrations()
    connection.commit()
