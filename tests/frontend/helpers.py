"""Helpers of the browser tests: watching a page's console and requests, ticking lists."""

from __future__ import annotations


class PageWatch:
    """Console errors, failed requests and every request's host, for one page."""

    def __init__(self, page, base_url: str):
        self.console_errors: list[str] = []
        self.page_errors: list[str] = []
        self.foreign: list[str] = []
        self.failed: list[str] = []
        self.requests: list[str] = []
        host = base_url.split("//", 1)[1].split("/", 1)[0]

        def on_request(req):
            self.requests.append(req.url)
            url = req.url
            if url.startswith(("data:", "blob:", "about:")):
                return
            netloc = url.split("//", 1)[1].split("/", 1)[0] if "//" in url else url
            if netloc != host and not netloc.startswith("127.0.0.1:"):
                self.foreign.append(url)

        page.on("request", on_request)
        page.on("console", lambda m: self.console_errors.append(f"{m.text} @ {m.location}")
                if m.type == "error" else None)
        page.on("pageerror", lambda e: self.page_errors.append(str(e)))
        page.on("requestfailed", lambda r: self.failed.append(f"{r.url}: {r.failure}"))

    def assert_clean(self, allow: list[str] | tuple[str, ...] = ()) -> None:
        """No request left 127.0.0.1, no uncaught error, no console error (but ``allow``-ed)."""
        assert not self.foreign, f"requests left 127.0.0.1: {self.foreign}"
        assert not self.page_errors, f"uncaught page errors: {self.page_errors}"
        errors = [e for e in self.console_errors if not any(a in e for a in allow)]
        assert not errors, f"console errors: {errors}"


def set_all_checked(page, selector: str, checked: bool = True) -> None:
    """Tick (or untick) every checkbox matching ``selector``, through locators: a live list
    may be re-rendered between a query and a click, which detaches an element handle."""
    boxes = page.locator(selector)
    for i in range(boxes.count()):
        boxes.nth(i).set_checked(checked)
