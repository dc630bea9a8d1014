"""The FastAPI application factory.

``create_app(settings)`` builds everything (no app, engine or settings at import time):
run it with ``uvicorn backend.app:create_app --factory`` or through ``vmast serve``.

Security: every ``/api`` call needs ``Authorization: Bearer <token>`` when
``settings.api_token`` is set (required on non-loopback addresses); request bodies are
limited to ``settings.max_upload_mb`` while they stream in (413, nothing stored); CORS is
closed unless ``settings.cors_origins`` names origins; pages carry security headers;
unknown ``Host`` names and cross-site changes are refused (:mod:`backend.security`).
"""

from __future__ import annotations

import hmac
import logging
from pathlib import Path
from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import ValidationError as PydanticValidationError
from sqlalchemy import func, select, text
from sqlalchemy.exc import IntegrityError
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from backend.api.deps import NotFound, SessionDep, SettingsDep
from backend.db import create_all, get_engine
from backend.models import WorkerHeartbeat, utcnow
from backend.services.batches import JobStateError
from backend.services.events import EventInUse
from backend.services.results import NotReady
from backend.settings import Settings, get_settings
from vmast.errors import VmastError

__all__ = ["create_app", "SECURITY_HEADERS", "PAGE_CSP"]

log = logging.getLogger(__name__)

DEFAULT_FRONTEND = Path(__file__).resolve().parents[1] / "frontend"

PAGE_CSP = ("default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
            "img-src 'self' data: blob:; font-src 'self' data:; connect-src 'self'; "
            "worker-src 'self' blob:; object-src 'none'; base-uri 'self'; form-action 'self'; "
            "frame-ancestors 'none'")
SECURITY_HEADERS = {
    "X-Content-Type-Options": "nosniff",
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "same-origin",
    "Cross-Origin-Opener-Policy": "same-origin",
}
#: Swagger UI (served from the swagger-ui-bundle package) starts itself with an inline
#: script, so /docs gets no page CSP
_NO_CSP_PREFIXES = ("/docs",)


class BodyTooLarge(HTTPException):
    def __init__(self, limit: int) -> None:
        super().__init__(413, f"request body is larger than the upload limit of "
                              f"{limit / 2**20:g} MB (VMAST_MAX_UPLOAD_MB)")


class GuardMiddleware:
    """Pure ASGI middleware: bearer token on /api, streaming body limit, security headers."""

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.limit = settings.max_upload_bytes
        self.token = settings.api_token.encode() if settings.api_token else None

    async def _reply(self, send: Send, status: int, detail: str,
                     extra: dict[str, str] | None = None) -> None:
        import json

        body = json.dumps({"detail": detail}).encode()
        headers = [(b"content-type", b"application/json"),
                   (b"content-length", str(len(body)).encode())]
        headers += [(k.lower().encode(), v.encode()) for k, v in
                    {**SECURITY_HEADERS, **(extra or {})}.items()]
        await send({"type": "http.response.start", "status": status, "headers": headers})
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path: str = scope.get("path", "")
        headers = {k.decode("latin-1").lower(): v.decode("latin-1")
                   for k, v in scope.get("headers", [])}
        # CORS preflights (OPTIONS) carry no credentials and return no data
        if self.token is not None and scope.get("method") != "OPTIONS" and (
                path == "/api" or path.startswith("/api/")):
            auth = headers.get("authorization", "")
            scheme, _, given = auth.partition(" ")
            if scheme.lower() != "bearer" or not hmac.compare_digest(
                    given.strip().encode(), self.token):
                await self._reply(send, 401, "missing or wrong API token: send "
                                  "'Authorization: Bearer <token>'",
                                  {"WWW-Authenticate": "Bearer"})
                return
        cl = headers.get("content-length")
        if cl is not None and cl.isdigit() and int(cl) > self.limit:
            await self._reply(send, 413, BodyTooLarge(self.limit).detail)
            return
        received = 0
        started = False

        async def limited_receive() -> Message:
            nonlocal received
            msg = await receive()
            if msg["type"] == "http.request":
                received += len(msg.get("body", b""))
                if received > self.limit:
                    raise BodyTooLarge(self.limit)
            return msg

        csp = not path.startswith(_NO_CSP_PREFIXES)

        async def send_with_headers(msg: Message) -> None:
            nonlocal started
            if msg["type"] == "http.response.start":
                started = True
                hs = list(msg.get("headers", []))
                present = {k.lower() for k, _ in hs}
                for k, v in SECURITY_HEADERS.items():
                    if k.lower().encode() not in present:
                        hs.append((k.lower().encode(), v.encode()))
                if csp and b"content-security-policy" not in present:
                    hs.append((b"content-security-policy", PAGE_CSP.encode()))
                msg = {**msg, "headers": hs}
            await send(msg)

        try:
            await self.app(scope, limited_receive, send_with_headers)
        except BodyTooLarge as e:
            if not started:
                await self._reply(send, 413, e.detail)
            else:  # pragma: no cover - the limit trips while reading, before any response
                raise


def _status_for(exc: Exception) -> int:
    if isinstance(exc, (EventInUse, JobStateError, NotReady)):
        return 409
    return 422


def _add_handlers(app: FastAPI) -> None:
    @app.exception_handler(VmastError)
    async def vmast_error(request: Request, exc: VmastError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=_status_for(exc))

    @app.exception_handler(IntegrityError)
    async def conflict(request: Request, exc: IntegrityError) -> JSONResponse:
        log.info("integrity error: %s", exc)
        return JSONResponse({"detail": "the request conflicts with a concurrent change "
                                       "(e.g. two new versions of one setup at once); retry"},
                            status_code=409)

    @app.exception_handler(NotFound)
    async def not_found(request: Request, exc: NotFound) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=404)

    @app.exception_handler(RequestValidationError)
    async def invalid_request(request: Request, exc: RequestValidationError) -> JSONResponse:
        from fastapi.encoders import jsonable_encoder

        from backend.storage import jsonable

        parts = []
        for err in exc.errors():
            loc = ".".join(str(p) for p in err.get("loc", ()) if p != "body")
            inp = err.get("input")
            val = "" if isinstance(inp, dict) or err.get("type") == "missing" else f" = {inp!r}"
            msg = "unknown key" if err.get("type") == "extra_forbidden" else \
                str(err.get("msg", "invalid")).removeprefix("Value error, ")
            parts.append(f"{loc}{val}: {msg}")
        # jsonable: a NaN / Infinity input is shown as null (JSON has neither)
        return JSONResponse({"detail": "; ".join(parts),
                             "errors": jsonable(jsonable_encoder(exc.errors()))},
                            status_code=422)

    @app.exception_handler(PydanticValidationError)
    async def invalid_model(request: Request, exc: PydanticValidationError) -> JSONResponse:
        return await invalid_request(request, RequestValidationError(exc.errors()))


def _broker_status(settings: Settings) -> str:
    if settings.uses_filesystem_broker:
        folder = Path(settings.broker_transport_options()["data_folder_in"])
        return "ok (filesystem)" if folder.is_dir() else f"missing folder {folder}"
    try:
        from kombu import Connection

        with Connection(settings.broker_url, connect_timeout=1.0) as conn:
            conn.ensure_connection(max_retries=1, timeout=1.0)
        return "ok"
    except Exception as e:  # noqa: BLE001 - health reports, never raises
        return f"unavailable: {type(e).__name__}: {e}"


def _supervised_pids(app: FastAPI) -> list[int]:
    sup = getattr(app.state, "supervisor", None)
    if sup is None:
        return []
    pids: Any = getattr(sup, "worker_pids", None)
    if pids is None:
        pids = getattr(sup, "pids", [])
    if callable(pids):
        pids = pids()
    return [int(p) for p in pids]


def _add_health(app: FastAPI) -> None:
    @app.get("/api/health", tags=["health"], summary="Database, broker and worker status")
    def health(request: Request, settings: SettingsDep, s: SessionDep) -> dict:
        from datetime import timedelta

        try:
            s.execute(text("SELECT 1"))
            database = "ok"
            since = utcnow() - timedelta(seconds=settings.stale_after_s)
            workers = s.scalar(select(func.count()).select_from(WorkerHeartbeat)
                               .where(WorkerHeartbeat.last_seen >= since)) or 0
        except Exception as e:  # noqa: BLE001
            database, workers = f"unavailable: {type(e).__name__}", 0
        broker = _broker_status(settings)
        from backend.store import disk_status

        disk = disk_status(settings)
        ok = database == "ok" and broker.startswith("ok") and disk["disk"] == "ok"
        return {"status": "ok" if ok else "degraded", "database": database, "broker": broker,
                "workers": int(workers), "worker_pids": _supervised_pids(request.app), **disk}


def _add_pages(app: FastAPI, frontend: Path) -> None:
    plotly_tag: list[str] = []

    def plotly_file() -> Path:
        import plotly

        p = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
        if not p.is_file():
            raise NotFound(f"plotly.min.js is not in the installed plotly package ({p})")
        return p

    def plotly_url() -> str:
        """plotly.min.js at a URL naming its content, so browsers may keep it for good."""
        if not plotly_tag:
            import hashlib
            plotly_tag.append(hashlib.sha256(plotly_file().read_bytes()).hexdigest()[:16])
        return f"/static/vendor/plotly-{plotly_tag[0]}.min.js"

    def page(name: str):
        def serve() -> Response:
            p = frontend / name
            if not p.is_file():
                raise NotFound(f"page {name} is missing: the dashboard is not installed in "
                               f"{frontend}")
            # the script tag (src=) or the preload link (href=, the results page)
            html = p.read_text(encoding="utf-8").replace('="/static/vendor/plotly.min.js"',
                                                         f'="{plotly_url()}"')
            return Response(html, media_type="text/html", headers={"Cache-Control": "no-cache"})
        return serve

    app.add_api_route("/", page("index.html"), methods=["GET"], include_in_schema=False)
    app.add_api_route("/compare", page("compare.html"), methods=["GET"], include_in_schema=False)
    app.add_api_route("/mounts", page("mounts.html"), methods=["GET"], include_in_schema=False)
    study_page = page("study.html")
    app.add_api_route("/studies", study_page, methods=["GET"], include_in_schema=False)

    @app.get("/studies/{study_id}", include_in_schema=False)
    def study_html(study_id: int) -> FileResponse:
        return study_page()

    job_page = page("job.html")

    event_page = page("event.html")

    @app.get("/events/{event_id}", include_in_schema=False)
    def event_html(event_id: int) -> FileResponse:
        return event_page()

    @app.get("/jobs/{job_id}", include_in_schema=False)
    def job_html(job_id: int) -> Response:
        return job_page()

    plotly_gz: list[bytes] = []

    def plotly_compressed() -> bytes:
        if not plotly_gz:
            import gzip
            plotly_gz.append(gzip.compress(plotly_file().read_bytes(), compresslevel=6))
        return plotly_gz[0]

    def warm_pages() -> None:
        """plotly.min.js's content tag and compressed copy (≈ 0.2 s), made before the first
        page asks for them (``vmast serve``'s warm-up thread, :func:`backend.warmup.warm_api`)."""
        plotly_url()
        plotly_compressed()

    app.state.warm_pages = warm_pages
    app.state.plotly_gz = plotly_gz       # (the compressed copy, once made: tests)

    def plotly_response(request: Request, cache_control: str) -> Response:
        """plotly.min.js, gzip-compressed (4.8 MB → 1.4 MB, compressed once per process) when
        the client accepts it: a quarter of the bytes to send, in one piece."""
        if "gzip" not in request.headers.get("accept-encoding", "").lower():
            return FileResponse(plotly_file(), media_type="text/javascript",
                                headers={"Cache-Control": cache_control})
        return Response(plotly_compressed(), media_type="text/javascript",
                        headers={"Cache-Control": cache_control, "Content-Encoding": "gzip",
                                 "Vary": "Accept-Encoding"})

    @app.get("/static/vendor/plotly.min.js", include_in_schema=False)
    def plotly_js(request: Request) -> Response:
        return plotly_response(request, "public, max-age=86400")

    @app.get("/static/vendor/plotly-{tag}.min.js", include_in_schema=False)
    def plotly_js_immutable(tag: str, request: Request) -> Response:
        if plotly_url() != f"/static/vendor/plotly-{tag}.min.js":
            raise NotFound(f"no plotly.min.js with content tag {tag!r} (have {plotly_url()})")
        return plotly_response(request, "public, max-age=31536000, immutable")

    app.mount("/static", StaticFiles(directory=frontend, check_dir=False), name="static")


def _add_offline_docs(app: FastAPI) -> None:
    """Swagger UI at /docs from the installed ``swagger-ui-bundle`` package (no CDN: test
    benches are often offline)."""
    from fastapi.openapi.docs import get_swagger_ui_html
    from fastapi.responses import HTMLResponse

    try:
        from swagger_ui_bundle import swagger_ui_path
    except ImportError:  # pragma: no cover - dependency missing: /openapi.json still works
        return
    assets = Path(str(swagger_ui_path))

    @app.get("/docs", include_in_schema=False)
    def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(openapi_url="/openapi.json", title="VMAST API",
                                   swagger_js_url="/docs/assets/swagger-ui-bundle.js",
                                   swagger_css_url="/docs/assets/swagger-ui.css",
                                   swagger_favicon_url="/docs/assets/favicon-32x32.png")

    app.mount("/docs/assets", StaticFiles(directory=assets, check_dir=False), name="docs-assets")


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the API for ``settings`` (default: :func:`get_settings` from the environment)."""
    settings = settings or get_settings()
    settings.ensure_dirs()
    create_all(settings)
    app = FastAPI(title="VMAST", version=_version(), docs_url=None, redoc_url=None,
                  description="Virtual multi-axis shaker table: events, setups, jobs, results.")
    _add_offline_docs(app)
    app.state.settings = settings
    app.state.supervisor = None
    _add_handlers(app)
    _add_health(app)
    from backend.api import events, job_list, jobs, parameter_sets, schedules, setups, studies
    from backend.services.studies import recover_studies

    app.include_router(events.router)
    for r in setups.routers:
        app.include_router(r)
    app.include_router(schedules.router)
    app.include_router(parameter_sets.router)
    app.include_router(job_list.router)  # /api/jobs/page, /stream before /api/jobs/{job_id}
    app.include_router(jobs.router)
    from backend.api import housekeeping, mapping, mounts

    housekeeping.install(app)
    app.include_router(mapping.router)
    app.include_router(mounts.router)
    app.include_router(studies.router)
    recover_studies(settings)

    @app.api_route("/api/{rest:path}", methods=["GET", "POST", "PUT", "DELETE", "PATCH"],
                   include_in_schema=False)
    def api_404(rest: str) -> None:
        raise NotFound(f"no API endpoint /api/{rest}")

    _add_pages(app, settings.frontend_dir or DEFAULT_FRONTEND)
    if settings.cors_origins:
        from fastapi.middleware.cors import CORSMiddleware

        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins,
                           allow_methods=["GET", "POST", "PUT", "DELETE"],
                           allow_headers=["Authorization", "Content-Type", "X-VMAST-Client"])
    app.add_middleware(GuardMiddleware, settings=settings)
    from backend.security import HostOriginGuard

    app.add_middleware(HostOriginGuard, settings=settings)  # outermost: before any work
    app.state.engine = get_engine(settings)
    return app


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("vmast")
    except Exception:  # noqa: BLE001
        return "0"
