"""Synthetic inputs for the service tests (reusable by the worker and dashboard tests).

* :func:`synthetic_dac_files` — a synthetic event with known truth (``vmast.synthetic``)
  as the DAC files a test lab would deliver: ``(file name, bytes)`` pairs.
* :func:`sine_dac_files` — simple sine channels as DAC files (no core beyond ``vmast.io``).
* :func:`drive_rpc3_file` — a drive file ``A_x … C_z`` [mm] as one RPC III file.
* :func:`pf24_texts` — the PF 2.4 vehicle and powertrain TOML texts.
* :func:`upload_event` — POST files to ``/api/events`` with a client.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from vmast.io.channel import Channel, ChannelSet

ROOT = Path(__file__).resolve().parents[2]
PF24 = ROOT / "examples" / "pf24"

__all__ = ["synthetic_event", "synthetic_dac_files", "sine_dac_files", "drive_rpc3_file",
           "pf24_texts", "upload_event", "dac_bytes_of"]


def dac_bytes_of(channel: Channel) -> bytes:
    from vmast.io.dac import dac_bytes

    return dac_bytes(channel)


@functools.lru_cache(maxsize=16)
def synthetic_event(*, duration_s: float = 6.0, fs_hz: float = 256.0, seed: int = 0):
    """A ``vmast.synthetic`` event on the PF 2.4 vehicle (cached: treat it as read-only)."""
    from vmast.config import load_vehicle
    from vmast.synthetic import make_event

    return make_event(duration_s=duration_s, fs_hz=fs_hz, seed=seed,
                      vehicle=load_vehicle(PF24 / "vehicle.toml"))


def synthetic_dac_files(*, name: str = "synth", duration_s: float = 6.0, fs_hz: float = 256.0,
                        seed: int = 0, extra: dict[str, np.ndarray] | None = None
                        ) -> list[tuple[str, bytes]]:
    """The synthetic event's channels ``1`` … ``9`` [g] as ``<name>_<id>.dac`` files.

    ``extra`` adds channels (id → samples, units N), e.g. measured mount loads.
    """
    ev = synthetic_event(duration_s=duration_s, fs_hz=fs_hz, seed=seed).event
    out = [(f"{name}_{c.name}.dac", dac_bytes_of(c)) for c in ev.channels]
    for cid, data in (extra or {}).items():
        c = Channel(name=cid, units="N", dt=ev.dt, data=np.asarray(data, dtype=float))
        out.append((f"{name}_{cid}.dac", dac_bytes_of(c)))
    return out


def sine_dac_files(*, name: str = "sine", n_channels: int = 9, n: int = 1024,
                   fs_hz: float = 512.0, units: str = "g") -> list[tuple[str, bytes]]:
    """``n_channels`` sines of different frequencies, ``<name>_<k>.dac`` (k = 1 …)."""
    t = np.arange(n) / fs_hz
    out = []
    for k in range(1, n_channels + 1):
        c = Channel(name=f"ch{k}", units=units, dt=1.0 / fs_hz,
                    data=0.1 * k * np.sin(2 * np.pi * (k + 1) * t))
        out.append((f"{name}_{k}.dac", dac_bytes_of(c)))
    return out


def drive_rpc3_file(*, name: str = "drive", n: int = 2048, fs_hz: float = 512.0,
                    amp_mm: float = 1.0) -> tuple[str, bytes]:
    """A smooth drive file ``A_x … C_z`` [mm] (faded in and out) as one RPC III file."""
    from vmast.io.rpc3 import rpc3_bytes

    t = np.arange(n) / fs_hz
    fade = np.sin(np.pi * t / t[-1]) ** 2
    names = [f"{a}_{x}" for a in "ABC" for x in "xyz"]
    data = np.stack([amp_mm * fade * np.sin(2 * np.pi * (3 + i) * t + i)
                     for i in range(len(names))], axis=1)
    cs = ChannelSet.from_array(data, names, "mm", 1.0 / fs_hz, name=name)
    return f"{name}.rsp", rpc3_bytes(cs)


def pf24_texts() -> tuple[str, str]:
    """(vehicle TOML, powertrain TOML) of the thesis PF 2.4 example."""
    return ((PF24 / "vehicle.toml").read_text(encoding="utf-8"),
            (PF24 / "powertrain.toml").read_text(encoding="utf-8"))


def upload_event(client, files: list[tuple[str, bytes]], *, name: str | None = None,
                 headers: dict | None = None):
    """POST ``files`` as the multipart field ``files`` (and ``name``) to /api/events."""
    data = {"name": name} if name is not None else None
    return client.post("/api/events",
                       files=[("files", (fn, b, "application/octet-stream")) for fn, b in files],
                       data=data, headers=headers)
