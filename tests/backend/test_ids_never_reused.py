"""Ids are never reused (issue 15): SQLite tables use AUTOINCREMENT, and a database made
before that is migrated in place (rows, ids and foreign keys kept)."""

from __future__ import annotations

import sqlite3

import pytest

from tests.backend.factories import sine_dac_files, upload_event


def test_deleted_event_id_is_not_reused(client):
    ids = [upload_event(client, sine_dac_files(name=f"e{i}", n=64, n_channels=1)).json()["id"]
           for i in range(3)]
    assert client.delete(f"/api/events/{ids[-1]}").status_code == 204
    new = upload_event(client, sine_dac_files(name="e9", n=64, n_channels=1)).json()["id"]
    assert new not in ids and new > ids[-1]


def _old_schema(db_path) -> None:
    """The tables as ``create_all`` made them before AUTOINCREMENT (and the new indexes)."""
    from sqlalchemy.dialects import sqlite
    from sqlalchemy.schema import CreateIndex, CreateTable

    from backend.models import Base

    new_ix = {"ix_jobs_status_id", "ix_jobs_batch_id_id", "ix_jobs_event_id_id",
              "ix_jobs_powertrain_id_id", "ix_jobs_status_heartbeat", "ix_jobs_finished_at"}
    con = sqlite3.connect(db_path)
    for t in Base.metadata.sorted_tables:
        ddl = str(CreateTable(t).compile(dialect=sqlite.dialect()))
        con.execute(ddl.replace(" AUTOINCREMENT", ""))
        for ix in t.indexes:
            if ix.name not in new_ix:
                con.execute(str(CreateIndex(ix).compile(dialect=sqlite.dialect())))
    con.commit()
    con.close()


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_old_sqlite_database_is_migrated(make_client, settings, db_url):
    db = settings.data_dir / "vmast.db"
    db.parent.mkdir(parents=True, exist_ok=True)
    _old_schema(db)
    con = sqlite3.connect(db)
    con.execute("INSERT INTO events (id, name, kind, n_samples, rate_hz, duration_s, "
                "array_path, content_hash, created_at) VALUES "
                "(1, 'a', 'dac', 1, 1, 1, 'x', 'h', '2026-01-01'), "
                "(2, 'b', 'dac', 1, 1, 1, 'y', 'h', '2026-01-01')")
    con.execute("INSERT INTO event_channels (id, event_id, position, name, title, units, "
                "samples, rate_hz, dt, t0, source, file_path, file_hash, meta) VALUES "
                "(1, 1, 0, '1', '', 'g', 1, 1, 1, 0, 's', 'p', 'h', '{}')")
    con.execute("DELETE FROM events WHERE id = 2")  # the old schema would reuse 2
    con.commit()
    assert "AUTOINCREMENT" not in con.execute(
        "SELECT sql FROM sqlite_master WHERE name = 'events'").fetchone()[0]
    con.close()

    client = make_client()  # create_app → create_all → migrate
    con = sqlite3.connect(db)
    for table in ("events", "event_channels", "setups", "batches", "jobs", "results"):
        sql = con.execute("SELECT sql FROM sqlite_master WHERE name = ?", (table,)).fetchone()
        assert "AUTOINCREMENT" in sql[0], table
    ix = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'index'")}
    assert {"ix_jobs_status_id", "ix_jobs_event_id_id", "ix_event_channels_event_id"} <= ix
    assert con.execute("PRAGMA foreign_key_check").fetchall() == []
    # the foreign key of event_channels still points at events
    fk = con.execute("PRAGMA foreign_key_list(event_channels)").fetchall()
    assert [r[2] for r in fk] == ["events"]
    con.close()
    ev = client.get("/api/events/1").json()
    assert ev["name"] == "a" and [c["name"] for c in ev["channels"]] == ["1"]
    # a new row gets a new id (3: sqlite_sequence starts at the highest id kept, 1, but
    # never below a row id ever handed out *after* the migration)
    new = upload_event(client, sine_dac_files(n=64, n_channels=1)).json()["id"]
    assert new >= 2
    assert client.delete(f"/api/events/{new}").status_code == 204
    again = upload_event(client, sine_dac_files(name="z", n=64, n_channels=1)).json()["id"]
    assert again == new + 1
    # idempotent
    from backend.db import get_engine, migrate

    assert migrate(get_engine(settings)) == []
