"""A malformed broker message does not crash the worker (issue 15).

Real ``vmast serve`` with one supervised worker on the filesystem broker: messages that
are not JSON, JSON that is not a Celery message, a Celery message with a body that does
not decode, and a task with a job id that is not a number are dropped into the queue
folder. The worker logs and discards each, keeps its pid, and runs the next real job.
"""

from __future__ import annotations

import base64
import json
import time
import uuid


def _drop(folder, payload: bytes) -> None:
    name = f"{int(time.monotonic() * 1000)}_{uuid.uuid4()}.vmast.msg"
    (folder / name).write_bytes(payload)


def _celery_message(body: bytes, *, task: str = "vmast.run_job") -> bytes:
    return json.dumps({
        "body": base64.b64encode(body).decode(), "content-encoding": "utf-8",
        "content-type": "application/json",
        "headers": {"lang": "py", "task": task, "id": str(uuid.uuid4()), "retries": 0,
                    "argsrepr": "", "kwargsrepr": "{}", "origin": "test"},
        "properties": {"correlation_id": str(uuid.uuid4()), "reply_to": "",
                       "delivery_mode": 2, "delivery_info": {"exchange": "",
                                                             "routing_key": "vmast"},
                       "priority": 0, "body_encoding": "base64",
                       "delivery_tag": str(uuid.uuid4())}}).encode()


def test_worker_survives_malformed_messages(start_service, event_factory):
    svc = start_service(workers=1)
    pids_before = svc.health()["worker_pids"]
    assert len(pids_before) == 1
    out = svc.data_dir / "broker" / "out"
    assert out.is_dir(), list((svc.data_dir / "broker").iterdir())
    _drop(out, b"this is not json \x00\xff")
    _drop(out, b'{"no": "celery here"}')
    _drop(out, b"[1, 2, 3]")
    _drop(out, _celery_message(b"\xff\xfe not json"))
    _drop(out, _celery_message(json.dumps([["not-a-number"], {}, {}]).encode()))
    _drop(out, _celery_message(json.dumps([[], {}, {}]).encode()))
    _drop(out, _celery_message(json.dumps([[1], {}, {}]).encode(), task="vmast.no_such_task"))
    time.sleep(3.0)  # the worker polls every 0.1 s: it has met every one of them
    folder, name = event_factory(5.0, seed=7)
    ev = svc.upload_event(folder, name)
    (job_id,) = svc.submit([ev])
    (job,) = svc.wait_jobs([job_id], timeout=180)
    assert job["status"] == "succeeded", (job, svc.logs())
    h = svc.health()
    assert h["worker_pids"] == pids_before, ("the worker was restarted", svc.logs())
    assert h["workers"] == 1
    left = [p.name for p in out.iterdir() if p.name.endswith(".msg")]
    assert left == [], left


def test_worker_survives_malformed_messages_on_redis(pg_redis_env, start_service,
                                                    event_factory):
    """The same on Redis (and PostgreSQL): malformed list entries are dropped."""
    import redis

    svc = start_service(workers=1, env=pg_redis_env)
    pids_before = svc.health()["worker_pids"]
    r = redis.Redis.from_url(pg_redis_env["VMAST_BROKER_URL"])
    for payload in (b"this is not json \xff", b'{"no": "celery here"}', b"[1, 2, 3]",
                    _celery_message(b"\xff\xfe not json"),
                    _celery_message(json.dumps([["not-a-number"], {}, {}]).encode())):
        r.lpush("vmast", payload)
    time.sleep(3.0)
    folder, name = event_factory(5.0, seed=8)
    (job_id,) = svc.submit([svc.upload_event(folder, name)])
    (job,) = svc.wait_jobs([job_id], timeout=180)
    assert job["status"] == "succeeded", (job, svc.logs())
    assert svc.health()["worker_pids"] == pids_before, ("the worker was restarted", svc.logs())
