"""The persisted records: every reschedule request and the decision answered to it (SQLAlchemy 2 typed ORM).

The schema is owned by the Alembic migrations in ``migrations/``; keep both in step.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import JSON, DateTime, Float, ForeignKey, Index, Integer, LargeBinary, String
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship


class Base(DeclarativeBase):
    pass


class RequestRecord(Base):
    """A received POST /reschedule body. ``request_id`` is the client's idempotency key (unique when given)."""

    __tablename__ = "requests"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    request_id: Mapped[str | None] = mapped_column(String(128), unique=True, nullable=True)
    received_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    body_sha256: Mapped[str] = mapped_column(String(64), index=True)
    # The body as compressed JSON (service/storage/packing.py); ``body`` holds it only in rows of revision 0001
    # that were never converted (none after the 0002 upgrade) and stays NULL otherwise.
    body: Mapped[dict | None] = mapped_column(JSON(none_as_null=True), nullable=True)
    body_z: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True)
    decision: Mapped[DecisionRecord | None] = relationship(back_populates="request", uselist=False)


class DecisionRecord(Base):
    """The answer to one request. ``response_z`` is the full response body as served (without timings of
    persist), compressed."""

    __tablename__ = "decisions"
    __table_args__ = (Index("ix_decisions_stream_created_at", "stream", "created_at"),)

    id: Mapped[str] = mapped_column(String(32), primary_key=True)  # the schedule id (uuid4 hex)
    request_pk: Mapped[int] = mapped_column(ForeignKey("requests.id", ondelete="CASCADE"), unique=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), index=True)
    s0: Mapped[int] = mapped_column(Integer)
    status: Mapped[str] = mapped_column(String(32))
    source: Mapped[str | None] = mapped_column(String(64), nullable=True)
    objective: Mapped[float | None] = mapped_column(Float, nullable=True)
    model_version: Mapped[str] = mapped_column(String(128))
    provenance: Mapped[dict] = mapped_column(JSON)
    timings: Mapped[dict] = mapped_column(JSON)
    response: Mapped[dict | None] = mapped_column(JSON(none_as_null=True), nullable=True)  # see body
    response_z: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True)
    shadow_objective: Mapped[float | None] = mapped_column(Float, nullable=True)
    shadow_gap: Mapped[float | None] = mapped_column(Float, nullable=True)
    stream: Mapped[str] = mapped_column(String(64), server_default="default")  # the dispatch stream
    bound: Mapped[float | None] = mapped_column(Float, nullable=True)  # proven lower bound on the objective
    certified_gap_pct: Mapped[float | None] = mapped_column(Float, nullable=True)
    request: Mapped[RequestRecord] = relationship(back_populates="decision")
