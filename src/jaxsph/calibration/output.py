"""Calibration output: ``result.h5`` (h5py) and ``model_vs_data.png`` (matplotlib, without pyplot).

Each file is written under a temporary name in the target directory and renamed when
complete, so a crash never leaves a file that looks finished.
"""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np

from jaxsph import plotting
from jaxsph.calibration.fit import FitResult

CURVES = {"x": "abscissa of each point", "data": "measured values", "sigma": "their standard errors",
          "model_init": "model at the start values", "model_fit": "model at the fitted values"}
LOSS_DESCRIPTION = ("loss per iteration (first: the start): mean of the squared residuals, each divided by "
                    "its sigma, or without sigma by the data's RMS")


def _unit_suffix(units: str) -> str:
    """' [units]' for the plot, nothing for a pure number."""
    return "" if units in ("", "1", "-") else f" [{units}]"


def _atomic(path: Path):
    path = Path(path)
    return path.with_name(f".{path.name}.partial{os.getpid()}")


def save_result(out_dir, result: FitResult, curves: dict, *, campaign: str, config_text: str = ""):
    """Write ``result.h5`` and ``model_vs_data.png`` into out_dir, each atomically.

    curves: {"x": (n,), "data": (n,), "sigma": (n,) or None, "model_init": (n,),
    "model_fit": (n,), "x_units": str, "y_units": str (the arrays' units, SI unless the data
    are in model units), "xlabel": str, "ylabel": str, "x_scale": float, "y_scale": float
    (the scales convert to the plotted units), "segments": [(label, indices)] or None}.
    In result.h5 every dataset has a ``units`` attribute: the curves theirs, ``values``,
    ``stderr`` and ``init`` one per parameter (as the ``units`` dataset), ``cov`` those of
    the parameter pairs, ``loss_history`` "1" (a mean of squared residuals normalised by sigma,
    or without sigma by the data's RMS); ``curves/segment`` labels each point (e.g. v_theta).
    Returns (h5 path, png path).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    h5p, pngp = out / "result.h5", out / "model_vs_data.png"
    tmp = _atomic(h5p)
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["campaign"] = campaign
            f.attrs["method"] = result.method
            f.attrs["converged"] = bool(result.converged)
            f.attrs["chi2_red"] = result.chi2_red
            f.attrs["n_data"] = result.n_data
            f.attrs["sigma_given"] = bool(result.sigma_given)
            f.attrs["wall_s"] = result.wall_s
            f.attrs["config"] = config_text
            f.create_dataset("names", data=np.array(result.names, dtype=h5py.string_dtype()))
            units = np.array(result.units or [""] * len(result.names), dtype=h5py.string_dtype())
            f.create_dataset("units", data=units)
            for k in ("values", "stderr", "init"):
                f[k] = getattr(result, k)
                f[k].attrs["units"] = units
            f["cov"] = result.cov
            f["cov"].attrs["units"] = "cov[i, j]: units[i] x units[j]"
            f["loss_history"] = result.loss_history
            f["loss_history"].attrs["units"] = "1"
            f["loss_history"].attrs["description"] = LOSS_DESCRIPTION
            g = f.create_group("curves")
            for k, desc in CURVES.items():
                if curves.get(k) is not None:
                    g[k] = np.asarray(curves[k], float)
                    g[k].attrs["units"] = curves["x_units" if k == "x" else "y_units"]
                    g[k].attrs["description"] = desc
            if curves.get("segments"):
                label = np.empty(np.asarray(curves["x"]).size, dtype=object)
                for lab, idx in curves["segments"]:
                    label[idx] = lab
                g.create_dataset("segment", data=label.astype(str).astype(object), dtype=h5py.string_dtype())
                g["segment"].attrs["units"] = ""
                g["segment"].attrs["description"] = "which quantity each point is"
            for k, v in result.extra.items():
                f.attrs[f"extra_{k}"] = v
        os.replace(tmp, h5p)
    finally:
        if tmp.exists():
            tmp.unlink()
    plot_result(pngp, result, curves)
    return h5p, pngp


def plot_result(path, result: FitResult, curves: dict):
    """Model vs data (left) and loss history (right), written atomically as PNG."""
    xs, ys = curves.get("x_scale", 1.0), curves.get("y_scale", 1.0)
    fig, (a, b) = plotting.subplots(1, 2, figsize=(10, 4))
    x = np.asarray(curves["x"]) * xs
    segs = curves.get("segments") or [("", slice(0, x.size))]
    for k, (lab, sl) in enumerate(segs):
        tag = f" {lab}" if lab else ""
        d = np.asarray(curves["data"])[sl] * ys
        if curves.get("sigma") is not None:
            a.errorbar(x[sl], d, yerr=np.asarray(curves["sigma"])[sl] * ys, fmt="o", ms=3,
                       color=f"C{k}", label=f"data{tag}")
        else:
            a.plot(x[sl], d, "o", ms=3, color=f"C{k}", label=f"data{tag}")
        if curves.get("model_init") is not None:
            a.plot(x[sl], np.asarray(curves["model_init"])[sl] * ys, ":", color=f"C{k}",
                   label="model, start" if k == len(segs) - 1 else None)
        a.plot(x[sl], np.asarray(curves["model_fit"])[sl] * ys, "-", color=f"C{k}",
               label=f"model, fitted{tag}")
    a.set_xlabel(curves.get("xlabel", "x"))
    a.set_ylabel(curves.get("ylabel", "y"))
    txt = "\n".join(f"{n} = {v:.4g} ± {e:.2g}{_unit_suffix(u)}"
                    for n, v, e, u in zip(result.names, result.values, result.stderr,
                                          result.units or [""] * len(result.names)))
    a.legend(fontsize=8)
    b.semilogy(np.arange(len(result.loss_history)), np.maximum(result.loss_history, 1e-300), "-o", ms=3)
    # the fitted values go on the loss panel, top right (the loss falls from the top left), so
    # that they cannot cover the data or the legend of the left panel
    b.text(0.98, 0.98, txt, transform=b.transAxes, ha="right", va="top", fontsize=8,
           bbox=dict(facecolor="white", edgecolor="0.7", alpha=0.9))
    b.set_xlabel("iteration")
    b.set_ylabel("loss (mean squared normalised residual)")
    fig.tight_layout()
    tmp = _atomic(Path(path))
    try:
        fig.savefig(tmp, dpi=110, format="png")
        os.replace(tmp, path)
    finally:
        plotting.close(fig)
        if tmp.exists():
            tmp.unlink()
    return Path(path)

