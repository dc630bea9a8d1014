"""Engine and session factories built from :class:`backend.settings.Settings`.

SQLite (the default, one file in the data directory) runs in WAL mode with a busy
timeout and foreign keys on, so the API and several worker processes can share it.
PostgreSQL is used through ``postgresql+psycopg://``. Engines are cached per URL
(one pool per process).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, cast

from sqlalchemy import CursorResult, Engine, create_engine, event
from sqlalchemy.orm import Session, sessionmaker

from backend.models import Base
from backend.settings import Settings

__all__ = ["rows_changed", "get_engine", "session_factory", "session_scope", "create_all",
           "migrate", "dispose_engines"]

_lock = threading.Lock()
_engines: dict[str, Engine] = {}
_factories: dict[str, sessionmaker[Session]] = {}

SQLITE_BUSY_TIMEOUT_S = 30.0


def _make_engine(url: str) -> Engine:
    if url.startswith("sqlite"):
        engine = create_engine(url, connect_args={"timeout": SQLITE_BUSY_TIMEOUT_S,
                                                  "check_same_thread": False},
                               pool_pre_ping=False)

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_conn, _record):  # pragma: no cover - trivial
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute(f"PRAGMA busy_timeout={int(SQLITE_BUSY_TIMEOUT_S * 1000)}")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.close()

        return engine
    return create_engine(url, pool_pre_ping=True, pool_size=5, max_overflow=10)


def rows_changed(result: Any) -> int:
    """Rows matched by an UPDATE/DELETE (the result of ``Session.execute``)."""
    return cast(CursorResult, result).rowcount


def get_engine(settings: Settings) -> Engine:
    """The (cached) engine of ``settings.database_url``."""
    url = settings.database_url
    with _lock:
        eng = _engines.get(url)
        if eng is None:
            if url.startswith("sqlite"):
                settings.data_dir.mkdir(parents=True, exist_ok=True)
            eng = _engines[url] = _make_engine(url)
        return eng


def session_factory(settings: Settings) -> sessionmaker[Session]:
    """A cached ``sessionmaker`` bound to the engine of ``settings``."""
    url = settings.database_url
    eng = get_engine(settings)
    with _lock:
        f = _factories.get(url)
        if f is None:
            f = _factories[url] = sessionmaker(eng, expire_on_commit=False)
            from backend.validation import refuse_nul_on_flush

            # NUL in any text column: a 422 naming the column, not PostgreSQL's 500
            event.listen(f, "before_flush", refuse_nul_on_flush)
        return f


@contextmanager
def session_scope(settings: Settings) -> Iterator[Session]:
    """A session in one transaction: committed on success, rolled back on an exception."""
    with session_factory(settings).begin() as s:
        yield s


def create_all(settings: Settings) -> None:
    """Create the tables that do not exist yet.

    Several processes (the API, workers) may start at once: a race on ``CREATE TABLE`` is
    retried, and the second round finds the tables in place.
    """
    import time

    from sqlalchemy.exc import DBAPIError

    for attempt in range(5):
        try:
            eng = get_engine(settings)
            Base.metadata.create_all(eng)
            _add_missing_columns(eng)
            migrate(eng)
            return
        except DBAPIError:
            if attempt == 4:
                raise
            time.sleep(0.2 * (attempt + 1))


def _add_missing_columns(engine: Engine) -> None:
    """Add nullable columns that a newer version of the models has and an existing database
    lacks (e.g. ``setups.derived_from_id``), so a database made by an older version keeps
    working. Only nullable columns are added; nothing is ever dropped or changed."""
    from sqlalchemy import inspect, text
    from sqlalchemy.exc import DBAPIError

    insp = inspect(engine)
    for table in Base.metadata.sorted_tables:
        if not insp.has_table(table.name):
            continue
        have = {c["name"] for c in insp.get_columns(table.name)}
        for col in table.columns:
            if col.name in have or not col.nullable:
                continue
            ddl = col.type.compile(dialect=engine.dialect)
            try:
                with engine.begin() as conn:
                    conn.execute(text(f'ALTER TABLE "{table.name}" ADD COLUMN "{col.name}" {ddl}'))
            except DBAPIError:  # another process added it at the same moment
                if col.name not in {c["name"] for c in inspect(engine).get_columns(table.name)}:
                    raise


def migrate(engine: Engine) -> list[str]:
    """Bring an older database up to the models; return what was done (idempotent).

    * SQLite tables created without ``AUTOINCREMENT`` (which reuses the id of a deleted
      last row) are rebuilt with it, rows and ids kept;
    * indexes added to the models since are created (``CREATE INDEX`` if missing).
    """
    done: list[str] = []
    if engine.dialect.name == "sqlite":
        done += _sqlite_autoincrement(engine)
    with engine.begin() as conn:
        from sqlalchemy import inspect

        insp = inspect(conn)
        for table in Base.metadata.sorted_tables:
            have = {ix["name"] for ix in insp.get_indexes(table.name)}
            for ix in table.indexes:
                if ix.name not in have:
                    ix.create(conn, checkfirst=True)
                    done.append(f"index {ix.name}")
    return done


def _sqlite_autoincrement(engine: Engine) -> list[str]:
    from sqlalchemy import text

    wanted = [t for t in Base.metadata.sorted_tables
              if t.dialect_options["sqlite"].get("autoincrement")]
    with engine.connect() as conn:
        sql = dict(conn.execute(text("SELECT name, sql FROM sqlite_master WHERE type = 'table'"))
                   .all())
    todo = [t for t in wanted if t.name in sql and "AUTOINCREMENT" not in (sql[t.name] or "")]
    if not todo:
        return []
    done = []
    with engine.connect() as conn:
        # no FK checks while tables are swapped, and no rewriting of other tables'
        # REFERENCES to the renamed copy (both are per-connection settings)
        conn.execute(text("PRAGMA foreign_keys = OFF"))
        conn.execute(text("PRAGMA legacy_alter_table = ON"))
        conn.commit()  # PRAGMA foreign_keys is a no-op inside a transaction
        try:
            with conn.begin():
                for t in todo:
                    old = f"_old_{t.name}"
                    indexes = conn.execute(text(
                        "SELECT name FROM sqlite_master WHERE type = 'index' AND "
                        "tbl_name = :t AND sql IS NOT NULL"), {"t": t.name}).scalars().all()
                    for ix in indexes:
                        conn.execute(text(f'DROP INDEX "{ix}"'))
                    conn.execute(text(f'ALTER TABLE "{t.name}" RENAME TO "{old}"'))
                    t.create(conn)
                    cols = ", ".join(f'"{c.name}"' for c in t.columns)
                    conn.execute(text(f'INSERT INTO "{t.name}" ({cols}) SELECT {cols} '
                                      f'FROM "{old}"'))
                    conn.execute(text(f'DROP TABLE "{old}"'))
                    done.append(f"{t.name}: AUTOINCREMENT")
                bad = conn.execute(text("PRAGMA foreign_key_check")).all()
                if bad:  # pragma: no cover - the copy keeps every row
                    raise RuntimeError(f"foreign keys broken by the migration: {bad[:5]}")
        finally:
            conn.execute(text("PRAGMA legacy_alter_table = OFF"))
            conn.execute(text("PRAGMA foreign_keys = ON"))
            conn.commit()
    return done


def dispose_engines() -> None:
    """Close every cached pool (tests; after ``fork``)."""
    with _lock:
        for eng in _engines.values():
            eng.dispose()
        _engines.clear()
        _factories.clear()
