"""Alembic environment: runs on the engine handed in by service.storage.migrate (or the configured URL)."""

from alembic import context
from sqlalchemy import create_engine

from service.storage.models import Base

config = context.config
engine = config.attributes.get("engine") or create_engine(config.get_main_option("sqlalchemy.url") or "")

with engine.connect() as connection:
    sqlite = connection.dialect.name == "sqlite"
    if sqlite:
        # Batch migrations on SQLite copy a table, drop the old one and rename the copy; with foreign keys on,
        # dropping ``requests`` would cascade into ``decisions``. The pragma only takes effect outside a
        # transaction: it is the connection's first statement (pysqlite begins one before DML only).
        connection.exec_driver_sql("PRAGMA foreign_keys=OFF")
    context.configure(connection=connection, target_metadata=Base.metadata, render_as_batch=True)
    with context.begin_transaction():
        context.run_migrations()
    connection.commit()
    if sqlite:
        connection.exec_driver_sql("PRAGMA foreign_keys=ON")
        connection.commit()
