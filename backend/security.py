"""The closed default: which ``Host`` a request may name, and which page may change data.

Two attacks reach a service bound to 127.0.0.1 from an ordinary web page in the user's own
browser, token or not:

* **DNS rebinding** — a page on ``evil.example`` re-points its name to 127.0.0.1 and then
  reads and deletes through its *own* origin. The browser sends ``Host: evil.example``; the
  service answers only the host names it is known by (:func:`allowed_hosts`): loopback names,
  the address it is bound to, and ``settings.allowed_hosts`` (``VMAST_ALLOWED_HOSTS``, comma
  separated; ``*`` switches the check off). Anything else → 400.
* **Cross-site requests** — a page on another origin POSTs a form, or ``fetch(...,
  {mode: "no-cors"})``, to ``http://127.0.0.1:8000/api/...``. The browser cannot read the
  answer, but the request itself would cancel a job or store an upload. Browsers mark such
  requests with ``Sec-Fetch-Site: cross-site`` / ``same-site`` and an ``Origin`` header
  naming the other page; every state-changing ``/api`` request (anything but GET, HEAD,
  OPTIONS) is refused (403) when ``Sec-Fetch-Site`` is neither ``same-origin`` nor ``none``,
  or when ``Origin`` is present and is neither this server's origin nor one of
  ``settings.cors_origins``.

Requests without either header come from programs (curl, Python, the CLI), not from a web
page, and pass; they still need the bearer token when one is set. The dashboard additionally
sends ``X-VMAST-Client: dashboard`` (a custom header a cross-site form cannot send and a
cross-site ``fetch`` cannot send without a CORS preflight, which the closed CORS refuses).
"""

from __future__ import annotations

import json
import socket
from urllib.parse import urlsplit

from starlette.types import ASGIApp, Receive, Scope, Send

from backend.settings import Settings

__all__ = ["HostOriginGuard", "allowed_hosts", "host_of", "SAFE_METHODS", "CLIENT_HEADER"]

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
#: header (and value) the dashboard's ``api.js`` sends on every call
CLIENT_HEADER = ("x-vmast-client", "dashboard")
_LOOPBACK_NAMES = ("localhost", "localhost.localdomain", "127.0.0.1", "::1")
_WILDCARD_BINDS = ("0.0.0.0", "::", "")


def host_of(value: str) -> str:
    """The host name of a ``Host`` header value or an origin, lower case, without port or
    IPv6 brackets (``"[::1]:8000"`` → ``"::1"``, ``"Example.COM."`` → ``"example.com"``)."""
    v = value.strip().lower()
    if "://" in v:
        v = urlsplit(v).netloc.rsplit("@", 1)[-1]
    if v.startswith("["):
        return v[1:].split("]", 1)[0]
    if v.count(":") == 1:
        v = v.split(":", 1)[0]
    return v.rstrip(".")


def allowed_hosts(settings: Settings) -> frozenset[str] | None:
    """Host names this service answers to; ``None`` when the check is off (``*``)."""
    extra = [host_of(h) for h in settings.allowed_hosts if h.strip()]
    if "*" in extra:
        return None
    names = {*_LOOPBACK_NAMES, host_of(settings.host), *extra}
    if settings.host.strip("[]") in _WILDCARD_BINDS:
        # bound to every interface (a token is then required): the machine's own names
        try:
            hn = socket.gethostname().lower()
            names |= {hn, socket.getfqdn().lower()}
        except OSError:  # pragma: no cover - no host name
            pass
    names.discard("")
    return frozenset(names)


def _origin_host_port(origin: str) -> tuple[str, int | None, str]:
    u = urlsplit(origin.strip().lower())
    try:
        port = u.port
    except ValueError:
        port = -1
    if port is None:
        port = {"http": 80, "https": 443}.get(u.scheme)
    return (u.hostname or "", port, u.scheme)


class HostOriginGuard:
    """Pure ASGI middleware: 400 for an unknown ``Host``, 403 for a cross-site change.

    See the module docstring for the rules.
    """

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.hosts = allowed_hosts(settings)
        self.cors = {o.strip().lower().rstrip("/") for o in settings.cors_origins}

    @staticmethod
    async def _reply(send: Send, status: int, detail: str) -> None:
        body = json.dumps({"detail": detail}).encode()
        await send({"type": "http.response.start", "status": status,
                    "headers": [(b"content-type", b"application/json"),
                                (b"content-length", str(len(body)).encode()),
                                (b"x-content-type-options", b"nosniff")]})
        await send({"type": "http.response.body", "body": body})

    def _same_origin(self, origin: str, host_header: str, scheme: str) -> bool:
        if origin.strip().lower().rstrip("/") in self.cors:
            return True
        if origin.strip().lower() == "null":
            return False
        o_host, o_port, o_scheme = _origin_host_port(origin)
        h = host_header.strip().lower()
        h_host = host_of(h)
        default = 443 if scheme in ("https", "wss") else 80
        if h.startswith("["):
            rest = h.split("]", 1)[1]
            h_port = int(rest[1:]) if rest.startswith(":") and rest[1:].isdigit() else default
        elif h.count(":") == 1 and h.split(":", 1)[1].isdigit():
            h_port = int(h.split(":", 1)[1])
        else:
            h_port = default
        return o_host == h_host and o_port == h_port

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers: dict[str, str] = {}
        for k, v in scope.get("headers", []):
            headers.setdefault(k.decode("latin-1").lower(), v.decode("latin-1"))
        host = headers.get("host", "")
        if self.hosts is not None and host_of(host) not in self.hosts:
            await self._reply(send, 400, (
                f"Host {host!r} is not a name of this server: allowed are "
                f"{', '.join(sorted(self.hosts))} (add names with VMAST_ALLOWED_HOSTS)"))
            return
        method = scope.get("method", "GET").upper()
        path: str = scope.get("path", "")
        if method not in SAFE_METHODS and (path == "/api" or path.startswith("/api/")):
            site = headers.get("sec-fetch-site", "").strip().lower()
            origin = headers.get("origin")
            if site and site not in ("same-origin", "none"):
                if origin is None or not self._same_origin(origin, host, scope.get("scheme", "http")):
                    await self._reply(send, 403, (
                        f"{method} {path} refused: the request comes from another site "
                        f"(Sec-Fetch-Site: {site}, Origin: {origin or '(none)'}); only the "
                        "dashboard of this server, or a program without a browser, may change "
                        "data (VMAST_CORS_ORIGINS lists other trusted origins)"))
                    return
            elif origin is not None and not self._same_origin(
                    origin, host, scope.get("scheme", "http")):
                await self._reply(send, 403, (
                    f"{method} {path} refused: Origin {origin!r} is not this server; only "
                    "the dashboard of this server, or a program without a browser, may "
                    "change data (VMAST_CORS_ORIGINS lists other trusted origins)"))
                return
        await self.app(scope, receive, send)
