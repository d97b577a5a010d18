"""Section 8: the apparent impedance z_app(jw) of the lower-arm support (eq. 29)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import plots
from ..impedance import amplitude_for, apparent_impedance, ideal_impedance, series_with_support
from ..runs import RunSpec, nominal_rig
from .base import (
    IMPEDANCE_TOLERANCE,
    Options,
    Report,
    Results,
    _get,
    _runs_json,
)


# -- Section 8: apparent impedance ------------------------------------------------------
def _sine_spec(o: Options, k: float, axis: int, f: float) -> RunSpec:
    base = o.common(noise=False, supervise=False)
    base["k_s_la"] = k
    return RunSpec(kind="sine", axis=axis, frequency=f, amplitude=amplitude_for(f), **base)


def _impedance_specs(o: Options) -> list[RunSpec]:
    sw = o.sweeps
    return [_sine_spec(o, k, a, f) for k in sw.imp_k_s for a in sw.imp_axes
            for f in sw.imp_frequency]


def _impedance_report(results: Results, o: Options, out: Path) -> Report:
    sw = o.sweeps
    rig = nominal_rig()
    freq = np.array(sw.imp_frequency)
    rows, data, files, notes, used = [], {}, [], [], []
    for k in sw.imp_k_s:
        spec0 = _sine_spec(o, k, sw.imp_axes[0], float(freq[0]))
        m = spec0.m_vd
        b = rig.planner.b_vd_per_m_vd * m
        k_vd = float(np.ravel([dict(o.planner).get("k_vd", rig.planner.k_vd[0])])[0])
        Z = np.full((len(freq), 3, 3), np.nan + 0j)
        for a in sw.imp_axes:
            for i, f in enumerate(freq):
                r = _get(results, _sine_spec(o, k, a, float(f)))
                used.append(r)
                s = r.summary
                F = np.array(s["F_re"]) + 1j * np.array(s["F_im"])
                Z[i, :, a] = apparent_impedance(F, complex(s["X_re"], s["X_im"]))
        f_fine = np.logspace(math.log10(freq.min()), math.log10(freq.max()), 200)
        z_d = ideal_impedance(f_fine, m, b, k_vd)
        z_series = series_with_support(z_d, k)
        measured = {f"|z_app| {'xyz'[a]}{'xyz'[a]} (simulated)": Z[:, a, a]
                    for a in sw.imp_axes}
        sigma = None
        magnitudes = {}
        if len(sw.imp_axes) == 3:
            sigma = np.array([np.linalg.svd(Z[i], compute_uv=False)[0] for i in range(len(freq))])
            magnitudes["largest singular value of Z_app"] = sigma
        ideal = {f"z_d = {m:g} s^2 + {b:g} s + {k_vd:g}": (f_fine, z_d),
                 "z_d k_s/(z_d + k_s), eq. (29)": (f_fine, z_series)}
        files.append(plots.impedance_plot(
            out / f"impedance_k{k:g}.png",
            title=f"Sec. 8: apparent impedance of the lower-arm support, k_s_la = {k:g} N/m",
            frequency=freq, measured=measured, ideal=ideal, bound=k,
            magnitudes=magnitudes).name)
        worst = 0.0
        for a in sw.imp_axes:
            for i, f in enumerate(freq):
                z = Z[i, a, a]
                zi = series_with_support(ideal_impedance(f, m, b, k_vd), k)
                ratio = abs(z) / k
                worst = max(worst, ratio)
                rows.append((k, "xyz"[a], f, abs(z), math.degrees(np.angle(z)), ratio,
                             abs(complex(zi)) / k,
                             "EXCESS" if ratio > 1 + IMPEDANCE_TOLERANCE else "ok"))
        ideal_peak = float(np.max(np.abs(z_series)) / k)
        if worst > 1 + IMPEDANCE_TOLERANCE:
            notes.append(f"k_s_la = {k:g} N/m: |z_app| reaches {worst:.3f} k_s_la (> bound + "
                         f"{100 * IMPEDANCE_TOLERANCE:.0f} %)")
        data[f"{k:g}"] = {"frequency_hz": freq, "Z_re": Z.real, "Z_im": Z.imag,
                          "sigma_max": sigma, "max_ratio_to_k_s": worst,
                          "ideal_series_max_ratio_to_k_s": ideal_peak,
                          "m_vd": m, "b_vd": b, "k_vd": k_vd}
    return Report(name="impedance",
                  title="Sec. 8: apparent impedance z_app(jw) of the lower-arm support "
                        "(eq. 29), |z|/k_s per axis",
                  header=("k_s_la N/m", "axis", "f Hz", "|z_app| N/m", "phase deg",
                          "|z|/k_s", "ideal |z_ser|/k_s", "bound"),
                  rows=rows, data={"by_k_s_la": data, "tolerance": IMPEDANCE_TOLERANCE,
                                   "sign": "Z_app = -F_h / X_h (force the human pushes against)",
                                   "runs": _runs_json(used)},
                  files=files, notes=notes)
