"""The Celery app's settings: the choices that make "a job is never lost" hold."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from backend.settings import get_settings
from worker.celery_app import QUEUE, REDIS_VISIBILITY_TIMEOUT_S, TASK_RUN_JOB, make_celery


@pytest.fixture
def clean_env(monkeypatch, tmp_path):
    for k in list(os.environ):
        if k.startswith("VMAST_"):
            monkeypatch.delenv(k)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_filesystem_broker_in_the_data_dir(clean_env):
    settings = get_settings(data_dir="rel-data")  # relative: folders must still be absolute
    app = make_celery(settings)
    c = app.conf
    assert app.vmast_settings is settings
    assert c.broker_url.startswith("filesystem://")
    opts = c.broker_transport_options
    broker = (clean_env / "rel-data" / "broker").resolve()
    for key in ("data_folder_in", "data_folder_out", "processed_folder", "control_folder"):
        p = Path(opts[key])
        assert p.is_absolute() and p.is_dir() and broker in p.parents, (key, p)
    assert opts["data_folder_in"] == opts["data_folder_out"]
    assert opts["store_processed"] is True  # a taken message is moved (renamed) atomically
    assert opts["polling_interval"] == pytest.approx(0.1)
    assert not (clean_env / "control").exists(), "kombu's default control folder in the cwd"


def test_delivery_guarantees(clean_env):
    c = make_celery(get_settings(data_dir="d")).conf
    assert c.task_acks_late is True
    assert c.task_reject_on_worker_lost is True
    assert c.worker_prefetch_multiplier == 1
    assert c.task_serializer == "json" and list(c.accept_content) == ["json"]
    assert c.task_ignore_result is True and not c.result_backend
    assert c.task_default_queue == QUEUE


def test_redis_broker_has_a_visibility_timeout(clean_env):
    app = make_celery(get_settings(data_dir="d", broker_url="redis://127.0.0.1:6379/3"))
    assert app.conf.broker_url == "redis://127.0.0.1:6379/3"
    assert app.conf.broker_transport_options == {"visibility_timeout": REDIS_VISIBILITY_TIMEOUT_S}
    assert not (clean_env / "d" / "broker").exists()


def test_the_task_takes_a_job_id(clean_env, monkeypatch):
    app = make_celery(get_settings(data_dir="d"))
    task = app.tasks[TASK_RUN_JOB]
    calls = []
    import backend.services.jobs as jobs

    monkeypatch.setattr(jobs, "run_job",
                        lambda settings, job_id, *, worker_id: calls.append((job_id, worker_id)))
    task.run("17")
    (job_id, worker_id), = calls
    assert job_id == 17 and worker_id.endswith(f":{os.getpid()}")
    from worker.tasks import current_job_id

    assert current_job_id() is None


def test_module_app_is_built_lazily_from_the_environment(clean_env, monkeypatch):
    import worker.celery_app as mod

    monkeypatch.setenv("VMAST_DATA_DIR", str(clean_env / "env-data"))
    monkeypatch.delitem(mod.__dict__, "app", raising=False)
    monkeypatch.delitem(mod.__dict__, "celery", raising=False)
    app = mod.app
    assert Path(app.conf.broker_transport_options["data_folder_in"]).is_relative_to(
        (clean_env / "env-data").resolve())
