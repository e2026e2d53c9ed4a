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

def _atomic(path: Path):
    path = Path(path)
    return path.with_name(f".{path.name}.partial{os.getpid()}")


def save_result(out_dir, result: FitResult, curves: dict, *, campaign: str, config_text: str = ""):
    """Write ``result.h5`` and ``model_vs_data.png`` into out_dir, each atomically.

    curves: {"x": (n,), "data": (n,), "sigma": (n,) or None, "model_init": (n,),
    "model_fit": (n,), "xlabel": str, "ylabel": str, "x_scale": float, "y_scale": float}
    (arrays in SI; the scales convert to the plotted units).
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
            f.create_dataset("units", data=np.array(result.units or [""] * len(result.names),
                                                    dtype=h5py.string_dtype()))
            f["values"] = result.values
            f["stderr"] = result.stderr
            f["cov"] = result.cov
            f["init"] = result.init
            f["loss_history"] = result.loss_history
            g = f.create_group("curves")
            for k in ("x", "data", "sigma", "model_init", "model_fit"):
                if curves.get(k) is not None:
                    g[k] = np.asarray(curves[k], float)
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
    txt = "\n".join(f"{n} = {v:.4g} ± {e:.2g}" for n, v, e in zip(result.names, result.values, result.stderr))
    a.legend(fontsize=8)
    b.semilogy(np.arange(len(result.loss_history)), np.maximum(result.loss_history, 1e-300), "-o", ms=3)
    # the fitted values go on the loss panel, top right (the loss falls from the top left), so
    # that they cannot cover the data or the legend of the left panel
    b.text(0.98, 0.98, txt, transform=b.transAxes, ha="right", va="top", fontsize=8,
           bbox=dict(facecolor="white", edgecolor="0.7", alpha=0.9))
    b.set_xlabel("iteration")
    b.set_ylabel("loss")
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

