"""Typed dependencies shared by the routers."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy.orm import Session

from backend.db import session_factory
from backend.settings import Settings

__all__ = ["SettingsDep", "SessionDep", "get_app_settings", "get_session", "NotFound",
           "get_or_404"]


class NotFound(LookupError):
    """Mapped to 404 by the app's exception handler."""


def get_app_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_session(request: Request) -> Iterator[Session]:
    """One session per request: committed when the handler returns, rolled back on errors."""
    settings = request.app.state.settings
    factory = session_factory(settings)
    with factory() as s:
        # a stalled writer makes a request wait this long (then 503), not 30 s or for ever
        if settings.is_sqlite:
            _busy_timeout(s, settings.db_busy_timeout_s)
        elif s.get_bind().dialect.name == "postgresql":
            # for this request's transaction only (SET LOCAL ends with it)
            s.connection().exec_driver_sql(
                f"SET LOCAL lock_timeout = {int(1000 * settings.db_busy_timeout_s)}")
        try:
            yield s
            s.commit()
        except BaseException:
            s.rollback()
            raise
        finally:
            if settings.is_sqlite:
                _busy_timeout(s, None)


def _busy_timeout(s: Session, seconds: float | None) -> None:
    from backend.db import SQLITE_BUSY_TIMEOUT_S

    ms = int(1000 * (SQLITE_BUSY_TIMEOUT_S if seconds is None else seconds))
    try:
        s.connection().exec_driver_sql(f"PRAGMA busy_timeout={ms}")
    except Exception:  # noqa: BLE001 - a closed connection keeps its pool default
        pass


SettingsDep = Annotated[Settings, Depends(get_app_settings)]
SessionDep = Annotated[Session, Depends(get_session)]


def get_or_404(s: Session, model, ident: int, what: str):
    row = s.get(model, ident)
    if row is None:
        raise NotFound(f"{what} {ident} does not exist")
    return row
