"""The shaking kernels compiled ahead of time: an extension module built at install.

numba compiles :func:`vmast.shaking._kernels.rhs`, the time loops and the drive's spline on
their first use in a process that finds nothing in its kernel cache (:mod:`vmast._numba_cache`):
about 60 yardsticks on a fresh install, a new user, a cleared cache or a container started
from an image without one. :func:`build` compiles them instead with numba's ahead-of-time
compiler (``numba.pycc``) into one extension module beside this file (``_aot_<stamp>.so``),
for the host CPU, from the very dispatchers the JIT uses: the same code, so the same results
bit for bit (tested) and the same speed. ``python3 dev.py`` and the container image build it
after installing (``vmast aot``); where it is absent, stale or cannot be built (no C
compiler) everything runs through the JIT as before.

*What is compiled.* Each entry of :data:`ENTRIES` for the argument types of models without
dynamic mount states — linear and tabulated springs, dampers, inclined and coupled mounts,
rotational bushings, links, half-shaft torque share them — found by running the kernels once
(:func:`_signatures`). A call whose arguments have other types (dynamic mounts, another
array layout) goes to the JIT dispatcher, which compiles it as before: each call's types are
checked (:class:`Kernel`), never assumed — the extension module's argument unboxing would not.

*Stamp.* The module's name is a hash of every kernel source file (as the kernel cache's), the
numba, llvmlite, NumPy and Python versions and the host CPU's name and features: an edited
kernel, an upgrade or another CPU finds no module of its stamp and takes the JIT.
``VMAST_AOT=0`` turns the module off (the JIT for everything); ``VMAST_AOT_DIR`` names another
directory to load it from (``vmast aot --dir``).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.machinery
import importlib.util
import json
import os
import platform
import shutil
import sys
import sysconfig
import tempfile
import threading
from pathlib import Path

import numpy as np

__all__ = ["ENTRIES", "Kernel", "build", "enabled", "loaded", "module_path", "stamp"]

#: the compiled entry points: name → (module, attribute of the JIT dispatcher)
ENTRIES = {
    "rhs": ("vmast.shaking._kernels", "rhs"),
    "run_heun": ("vmast.shaking._kernels", "run_heun"),
    "run_rk4": ("vmast.shaking._kernels", "run_rk4"),
    "run_etd4": ("vmast.shaking._etd", "run_etd4"),
    "spline_rows": ("vmast.shaking._spline", "spline_rows"),
}

_HERE = Path(__file__).resolve().parent
#: where :func:`_load` looks for the module (None: ``$VMAST_AOT_DIR``, else beside this file)
DIRECTORY: Path | None = None


def enabled() -> bool:
    """False when ``VMAST_AOT=0`` (or ``false``/``no``/``off``)."""
    return os.environ.get("VMAST_AOT", "1").strip().lower() not in ("0", "false", "no", "off")


@functools.cache
def stamp() -> str:
    """The hash naming the module of this source version, toolchain and CPU."""
    import llvmlite
    import llvmlite.binding as llvm
    import numba

    from vmast._numba_cache import _file_digest, _kernel_sources
    h = hashlib.sha256()
    for src in _kernel_sources():
        h.update(f"{Path(src).name}:{_file_digest(src)};".encode())
    h.update(f"{numba.__version__};{llvmlite.__version__};{np.__version__};{sys.version};"
             f"{platform.machine()};{llvm.get_host_cpu_name()};"
             f"{llvm.get_host_cpu_features().flatten()}".encode())
    return h.hexdigest()[:20]


def module_name() -> str:
    return f"_aot_{stamp()}"


def module_path(directory: Path | None = None) -> Path:
    """Where the module of this stamp is (or would be) built."""
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or importlib.machinery.EXTENSION_SUFFIXES[0]
    return (directory or _HERE) / f"{module_name()}{suffix}"


# --------------------------------------------------------------------------- argument types

def _spec(t) -> list:
    """A JSON description of the numba type ``t`` (an export's argument, :func:`_fits`)."""
    from numba.core import types
    if isinstance(t, types.Array):
        return ["array", str(np.dtype(t.dtype.name)), t.ndim, t.layout, bool(t.mutable)]
    if isinstance(t, types.BaseTuple):
        return ["tuple", [_spec(e) for e in t.types]]
    if t == types.float64:
        return ["float"]
    if t == types.int64:
        return ["int"]
    if t == types.boolean:
        return ["bool"]
    if t == types.none:
        return ["none"]
    raise TypeError(f"no ahead-of-time form for the argument type {t}")


def _fits(t, spec) -> bool:
    """Whether a value of the numba type ``t`` (``numba.typeof`` of an argument) may be passed
    where the export's argument of type ``spec`` (:func:`_spec`) is: the same type, or an
    array of the same dtype and rank where the export takes any layout ('A')."""
    from numba.core import types
    kind = spec[0]
    if kind == "array":
        return (isinstance(t, types.Array) and t.ndim == spec[2] and t.aligned
                and str(np.dtype(t.dtype.name)) == spec[1]
                and (spec[3] == "A" or t.layout == spec[3]) and (t.mutable or not spec[4]))
    if kind == "tuple":
        return (isinstance(t, types.BaseTuple) and len(t.types) == len(spec[1])
                and all(_fits(e, s) for e, s in zip(t.types, spec[1], strict=True)))
    return not isinstance(t, (types.Array, types.BaseTuple)) and _spec(t) == spec


# --------------------------------------------------------------------------- loading

_LOCK = threading.Lock()
_MISS = object()
_fingerprint = None
_STATE: dict[str, object] = {}


def _load():
    """(the extension module, {entry: [(compiled function, argument specs), …]}) of this
    stamp, or None (absent, disabled or unloadable); loaded once per process."""
    if "mod" in _STATE:
        return _STATE["mod"]
    with _LOCK:
        if "mod" in _STATE:
            return _STATE["mod"]
        res = None
        global _fingerprint
        # (imported here: a module-level numba import would make this file one of the kernel
        # sources, whose edits invalidate every cached kernel)
        from numba._dispatcher import compute_fingerprint as _fingerprint
        if enabled():
            try:
                d = DIRECTORY or os.environ.get("VMAST_AOT_DIR") or None
                path = module_path(Path(d) if d else None)
                meta = path.with_name(module_name() + ".json")
                if path.is_file() and meta.is_file():
                    table = json.loads(meta.read_text(encoding="utf-8"))
                    spec = importlib.util.spec_from_file_location(module_name(), path)
                    mod = importlib.util.module_from_spec(spec)
                    spec.loader.exec_module(mod)
                    variants = {name: [(getattr(mod, e["export"]), e["args"])
                                       for e in table["exports"] if e["entry"] == name]
                                for name in ENTRIES}
                    res = (mod, variants)
            except Exception as exc:     # a damaged or foreign file: the JIT, and say why
                print(f"vmast: the ahead-of-time kernels are not used ({exc})", file=sys.stderr)
                res = None
        _STATE["mod"] = res
        return res


def loaded() -> bool:
    """Whether this process runs the ahead-of-time kernels (loading them if not yet)."""
    return _load() is not None


def _reset() -> None:
    """Forget the loaded module (tests: after building one, or changing ``VMAST_AOT``)."""
    with _LOCK:
        _STATE.clear()
        for k in _KERNELS:
            k._by_fp.clear()


class Kernel:
    """One entry point: the ahead-of-time variant the call's argument types fit, or the JIT
    dispatcher (which compiles on first use) when none does. As numba's own dispatcher, by
    the arguments' type fingerprint (numba's, computed in C: 1.4 µs for the right-hand
    side's arguments: dtype, rank, layout and writability of every array); the types of a
    fingerprint not seen before are checked once (:func:`_fits`). (Alignment is not in the
    fingerprint: an array of doubles at an address that is no multiple of 8 — never one
    NumPy allocates — would run the code compiled for aligned ones, which on x86 only reads
    it more slowly.)"""

    def __init__(self, name: str):
        self.name = name
        self._jit = None
        self._by_fp: dict[bytes, object] = {}
        #: calls that ran ahead-of-time code (tests)
        self.aot_calls = 0

    def jit(self):
        if self._jit is None:
            mod, attr = ENTRIES[self.name]
            self._jit = getattr(importlib.import_module(mod), attr)
        return self._jit

    def _resolve(self, args, variants):
        import numba
        try:
            ts = [numba.typeof(a) for a in args]
            for fn, specs in variants:
                if len(specs) == len(ts) and all(_fits(t, sp)
                                                 for t, sp in zip(ts, specs, strict=True)):
                    return fn
        except Exception:       # a type with no ahead-of-time form: the JIT's business
            pass
        return None

    def __call__(self, *args):
        st = _STATE.get("mod", _MISS)
        if st is _MISS:
            st = _load()
        if st is not None:
            try:
                fp = _fingerprint(args)
            except Exception:       # a value numba has no fingerprint for: the JIT says why
                fp = None
            if fp is not None:
                fn = self._by_fp.get(fp, _MISS)
                if fn is _MISS:
                    fn = self._by_fp[fp] = self._resolve(args, st[1][self.name])
                if fn is not None:
                    self.aot_calls += 1
                    return fn(*args)
        return self.jit()(*args)


rhs = Kernel("rhs")
run_heun = Kernel("run_heun")
run_rk4 = Kernel("run_rk4")
run_etd4 = Kernel("run_etd4")
spline_rows = Kernel("spline_rows")
_KERNELS = (rhs, run_heun, run_rk4, run_etd4, spline_rows)


# --------------------------------------------------------------------------- building

def _reference_signatures() -> dict[str, list]:
    """Run every entry once through the JIT on the reference models (PF 2.4 on basic and on
    tabulated bushings, a drive of two chunks: the loops' output arguments are slices, as on
    every long drive; those compiled for slices take whole arrays too) with each method; the
    argument types each dispatcher was compiled for. Meant for a fresh interpreter
    (:func:`_signatures`): the dispatchers list every type their process compiled."""
    from vmast.config import load_powertrain
    from vmast.drivefile import make_drive_file
    from vmast.shaking import shake
    from vmast.synthetic import make_event
    from vmast.warmup import _POWERTRAIN

    ev = make_event(duration_s=40.0, fs_hz=512.0, seed=0, ramp_s=0.25)
    drive = make_drive_file(ev.event, ev.vehicle, preset="accurate").drive
    curve = {"deflection_mm": [-8.0, -2.0, 0.0, 2.0, 8.0],
             "force_n": [-21000.0, -4400.0, 0.0, 4400.0, 21000.0]}
    nonlinear = dict(_POWERTRAIN, name="aot-curves",
                     mounts={m: dict(v, curve={a: curve for a in "xyz"})
                             for m, v in _POWERTRAIN["mounts"].items()})
    for pt in (load_powertrain(_POWERTRAIN), load_powertrain(nonlinear)):
        for method in ("accurate", "heun", "rk4"):
            shake(drive, pt, method=method)
    return {name: list(Kernel(name).jit().signatures) for name in ENTRIES}


_REFERENCE_RUN = """
import pickle, sys
from vmast.shaking import _aot
sigs = _aot._reference_signatures()
with open(sys.argv[1], "wb") as f:
    pickle.dump(sigs, f)
"""


def _signatures() -> dict[str, list]:
    """The argument types of :func:`_reference_signatures`, found in a fresh interpreter
    (``VMAST_AOT=0``: the JIT runs everything there), then compiled here too (from the kernel
    cache the child filled): exactly the reference runs' types, whatever this process has
    compiled before — a test session's dispatchers also hold the variants of dynamic mounts,
    which the module must leave to the JIT."""
    import pickle
    import subprocess

    root = str(_HERE.parents[1])
    env = dict(os.environ, VMAST_AOT="0")
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    with tempfile.TemporaryDirectory(prefix="vmast-aot-sigs-") as tmp:
        out = Path(tmp) / "signatures.pickle"
        r = subprocess.run([sys.executable, "-c", _REFERENCE_RUN, str(out)], env=env,
                           capture_output=True, text=True, check=False)
        if r.returncode != 0 or not out.is_file():
            tail = (r.stderr or r.stdout).strip().splitlines()[-5:]
            raise RuntimeError("the reference shakes that find the kernels' argument types "
                               f"failed (exit {r.returncode}): " + " / ".join(tail))
        sigs = pickle.loads(out.read_bytes())   # noqa: S301 (our own child's output)
    for name, lst in sigs.items():
        disp = Kernel(name).jit()
        for sig in lst:
            if sig not in disp.overloads:    # (eagerly compiled ones are there already)
                disp.compile(sig)
    return sigs


def build(directory: Path | None = None, *, verbose: bool = False) -> Path:
    """Compile :data:`ENTRIES` ahead of time into the module of this stamp in ``directory``
    (default: beside this file); removes modules of other stamps there. Returns its path.
    Raises what numba's compiler or the C toolchain raise when it cannot be built."""
    import warnings

    import numba
    with warnings.catch_warnings():
        # pycc is "pending deprecation" since numba 0.57, with no replacement yet; where a
        # numba without it fails here, `vmast aot` says so and the JIT compiles as before
        warnings.simplefilter("ignore")
        from numba.pycc import CC

    directory = Path(directory or _HERE)
    sigs = _signatures()
    name = module_name()
    exports = []
    with tempfile.TemporaryDirectory(prefix="vmast-aot-") as tmp:
        cc = CC(name)
        cc.output_dir = tmp
        cc.target_cpu = "host"
        cc.verbose = verbose
        for entry, lst in sigs.items():
            disp = Kernel(entry).jit()
            for i, sig in enumerate(lst):
                ret = disp.overloads[sig].signature.return_type
                export = f"{entry}__{i}"
                params = ", ".join(f"a{j}" for j in range(len(sig)))
                ns = {"disp": disp}
                exec(f"def {export}({params}):\n    return disp({params})\n", ns)  # noqa: S102
                cc.export(export, ret(*sig))(ns[export])
                exports.append({"entry": entry, "export": export,
                                "args": [_spec(t) for t in sig]})
        cc.compile()
        built = next(Path(tmp).glob(f"{name}*"))
        directory.mkdir(parents=True, exist_ok=True)
        target = module_path(directory)
        meta = target.with_name(name + ".json")
        # each file whole or not at all (another process may be loading or building them)
        part = target.with_name(f"{target.name}.{os.getpid()}.part")
        shutil.copyfile(built, part)
        os.replace(part, target)
        mpart = meta.with_name(f"{meta.name}.{os.getpid()}.part")
        mpart.write_text(json.dumps({"stamp": stamp(), "numba": numba.__version__,
                                     "exports": exports}, indent=1), encoding="utf-8")
        os.replace(mpart, meta)
    for old in directory.glob("_aot_*"):
        if old.name not in (target.name, meta.name) and not old.name.endswith(".part"):
            try:
                old.unlink()
            except OSError:
                pass
    _reset()
    return target
