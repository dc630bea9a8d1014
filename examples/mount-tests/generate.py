"""Generate the example bushing tests of this folder from known parameters (ground truth).

Run ``python examples/mount-tests/generate.py`` to rewrite them. Written from the equations
(``docs/mounts.md``), not with VMAST's model code, so the tests can use them as independent
ground truth. Measurement noise: 0.5 % in |K*| and 0.2° in δ (tables), 0.2 % of the force range
(time histories), seeded.

* ``rubber-z.csv``: rubber mount, axis z: static 400 N/mm, Maxwell (300 N/mm, 1.2 N·s/mm) and
  (150 N/mm, 0.08 N·s/mm), slip (400 N/mm, 25 N) and (200 N/mm, 60 N); amplitudes 0.1, 0.3,
  0.5, 1.0 mm; 10 log-spaced frequencies 1–100 Hz; preload 1200 N.
* ``hydro-z.csv``: hydromount, axis z: static 800 N/mm, Maxwell (300 N/mm, 1.2 N·s/mm), fluid
  branch k_h = 200 N/mm, m_h = 30 kg, c_h = 0.5 N·s/mm (loss peak near 11 Hz); amplitudes 0.1,
  0.5, 1.0 mm; 12 log-spaced frequencies 1–100 Hz.
* ``sine/rubber-z-<f>hz-<a>mm.csv``: sine-test time histories of a spring + Maxwell branch
  (400 N/mm; 300 N/mm, 1.2 N·s/mm) at 0.5 mm, 8 cycles each, 128 samples per cycle.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

HERE = Path(__file__).resolve().parent


def kstar(k, maxwell, slip, hydro, f, A):
    w = 2 * np.pi * np.asarray(f, float)
    K = k + 0j * w
    for ki, ci in maxwell:
        tau = ci / ki
        K = K + ki * 1j * w * tau / (1 + 1j * w * tau)
    for kj, fj in slip:
        s = kj * A > fj
        r = np.where(s, fj / (kj * A), 1.0)
        b = np.arccos(1 - 2 * r)
        K = K + np.where(s, kj / np.pi * (b - 0.5 * np.sin(2 * b))
                         + 4j * fj / (np.pi * A) * (1 - r), kj)
    if hydro:
        kh, mh, ch = hydro
        num = -mh * w**2 + 1j * w * ch * 1e3
        K = K + kh * num / (kh * 1e3 + num)
    return K


def table(path, k, maxwell, slip, hydro, freqs, amps, preload, seed):
    rng = np.random.default_rng(seed)
    lines = ["# synthetic bushing test (examples/mount-tests/generate.py); amplitude = peak",
             "frequency_hz, amplitude_mm, stiffness_n_per_mm, loss_angle_deg, preload_n"]
    for a in amps:
        for f in freqs:
            K = kstar(k, maxwell, slip, hydro, f, a)
            mag = abs(K) * (1 + 0.005 * rng.standard_normal())
            d = np.degrees(np.angle(K)) + 0.2 * rng.standard_normal()
            lines.append(f"{f:.4g}, {a:g}, {mag:.2f}, {d:.3f}, {preload:g}")
    path.write_text("\n".join(lines) + "\n")


def sine(path, f, A, seed):
    w = 2 * np.pi * f
    t = np.arange(8 * 128) / (128 * f)
    sol = solve_ivp(lambda s, F: 300.0 * A * w * np.cos(w * s) - F / (1.2 / 300.0), (0, t[-1]),
                    [0.0], t_eval=t, rtol=1e-10, atol=1e-10)
    x = A * np.sin(w * t)
    force = 400.0 * x + sol.y[0] + 1200.0
    force += 0.002 * np.ptp(force) * np.random.default_rng(seed).standard_normal(t.size)
    rows = ["time_s, displacement_mm, force_n"]
    rows += [f"{a:.9g}, {b:.6f}, {c:.4f}" for a, b, c in zip(t, x, force, strict=True)]
    path.write_text("\n".join(rows) + "\n")


def main() -> None:
    freqs = np.geomspace(1.0, 100.0, 10)
    table(HERE / "rubber-z.csv", 400.0, [(300.0, 1.2), (150.0, 0.08)],
          [(400.0, 25.0), (200.0, 60.0)], None, freqs, [0.1, 0.3, 0.5, 1.0], 1200.0, 1)
    table(HERE / "hydro-z.csv", 800.0, [(300.0, 1.2)], [], (200.0, 30.0, 0.5),
          np.geomspace(1.0, 100.0, 12), [0.1, 0.5, 1.0], 1500.0, 2)
    (HERE / "sine").mkdir(exist_ok=True)
    for i, f in enumerate((1.0, 3.0, 10.0, 30.0, 80.0)):
        sine(HERE / "sine" / f"rubber-z-{f:g}hz-0.5mm.csv", f, 0.5, 10 + i)


if __name__ == "__main__":
    main()
