"""Where numba keeps VMAST's compiled kernels: one persistent cache per user, shared by every
process, clone and install of the same source.

Numba's own ``cache=True`` writes next to the source (``__pycache__``) and keys the directory
on the source file's absolute path, so a fresh clone or a second install compiles everything
again (tens of seconds), and a read-only install falls back to a per-path user directory.
Importing this module (the kernel packages do it before defining their kernels) puts
:class:`VmastCacheLocator` first in numba's list of cache locators for VMAST's own files:

* directory: ``$NUMBA_CACHE_DIR`` when set (respected as numba does), otherwise the user cache
  directory (``$XDG_CACHE_HOME/vmast/numba``, by default ``~/.cache/vmast/numba``), with one
  sub-directory per source file *named by the file's content hash* — the same source at any
  path shares one cache entry, and an edited file gets a new one;
* freshness: numba's own content-hash stamp, and numba's index key (signature, target CPU
  and the function's bytecode hash), so a stale or foreign entry is never loaded.

If that directory cannot be created or written, numba's default locators apply unchanged.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
from pathlib import Path

from numba.core import caching, config

__all__ = ["VmastCacheLocator", "cache_root", "install"]

_PKG = Path(__file__).resolve().parent


def cache_root() -> Path:
    """The directory holding VMAST's compiled kernels (``$NUMBA_CACHE_DIR`` wins)."""
    if config.CACHE_DIR:
        return Path(config.CACHE_DIR).expanduser().resolve()
    from numba.misc.appdirs import AppDirs
    return Path(AppDirs(appname="vmast", appauthor=False).user_cache_dir) / "numba"


_DIGESTS: dict[tuple[str, float, int], str] = {}


def _file_digest(path: str) -> str:
    st = os.stat(path)
    key = (path, st.st_mtime, st.st_size)
    if key not in _DIGESTS:
        _DIGESTS[key] = hashlib.sha256(Path(path).read_bytes()).hexdigest()[:20]
    return _DIGESTS[key]


@functools.cache
def _kernel_sources() -> tuple[str, ...]:
    """VMAST's files that define compiled functions (they import from numba)."""
    pat = re.compile(r"^(from numba[\w.]* import|import numba)", re.M)
    return tuple(sorted(str(p) for p in _PKG.rglob("*.py")
                        if pat.search(p.read_text(encoding="utf-8", errors="replace"))))


def _content_digest(path: str) -> str:
    """The file's content hash, combined with that of every other kernel source: numba's
    cache knows only the file a function is defined in, while a kernel inlines functions and
    overloads from other files (the dynamic mount elements), so an edit there must not load a
    stale compiled caller."""
    h = hashlib.sha256(_file_digest(path).encode())
    for src in _kernel_sources():
        h.update(_file_digest(src).encode())
    return h.hexdigest()[:20]


# numba < 0.62 spelt these with a leading underscore
_CacheImpl = getattr(caching, "CacheImpl", None) or caching._CacheImpl


class VmastCacheLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
    """Cache locator for the kernels in VMAST's own source files (see the module text)."""

    def __init__(self, py_func, py_file) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        rel = Path(py_file).resolve().relative_to(_PKG.parent).with_suffix("")
        self._cache_path = str(cache_root() / f"{'.'.join(rel.parts)}-{_content_digest(py_file)}")

    def get_cache_path(self) -> str:
        return self._cache_path

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            Path(py_file).resolve().relative_to(_PKG)
        except (ValueError, OSError):
            return None                     # not one of VMAST's files: numba's defaults
        return super().from_function(py_func, py_file)   # None if the dir is not writable


def install() -> None:
    """Put :class:`VmastCacheLocator` first in numba's locator list (idempotent)."""
    classes = _CacheImpl._locator_classes
    if VmastCacheLocator not in classes:
        classes.insert(0, VmastCacheLocator)


install()
