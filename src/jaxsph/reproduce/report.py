"""The report of ``jaxsph reproduce``: ``report.md`` (a table per figure, plots, notes) and ``results.json``."""

from __future__ import annotations

import dataclasses
import json
import os
import platform

import jax
import numpy as np

from jaxsph import __version__
from jaxsph.reproduce.settings import SCALES

def _md_escape(s: str) -> str:
    """Escape table separators in a markdown cell."""
    return str(s).replace("|", "\\|")


def _cpu_model() -> str:
    """The CPU's model name (Linux: /proc/cpuinfo), else what ``platform`` says."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def write_report(out_dir, figure: str, scale_name: str, results: list, wall: float, scale=None):
    """Write out_dir/report.md and out_dir/results.json (each atomically) for the ``FigureResult``s
    ``results``; records the scale, the total wall time [s] and the jaxsph, jax, numpy and CPU
    versions (chaotic runs differ in their digits between them). Returns the report's path."""
    versions = {"jaxsph": __version__, "jax": jax.__version__, "numpy": np.__version__, "cpu": _cpu_model()}
    lines = [f"# jaxsph reproduce {figure} (scale {scale_name})", "",
             "Wang, Canic, Kokot, Snezhko & Aranson, Phys. Rev. Fluids 4, 013701 (2019), beside this "
             "simulator's numbers. 'Model' says which model produced each number of ours. Nothing here is "
             "tuned to the paper's values; a criterion marked NOT met is a real disagreement.", "",
             f"Scale: {scale_name} ({scale or SCALES[scale_name]}); total wall time {wall:.1f} s; "
             + ", ".join(f"{k} {v}" for k, v in versions.items()) + ".", ""]
    for res in results:
        lines += [f"## {res.name}: {res.title}", "", "| quantity | paper | ours | model | criterion |",
                  "|---|---|---|---|---|"]
        for row in res.rows:
            lines.append("| " + " | ".join(_md_escape(x) for x in (row.quantity, row.paper, row.ours, row.model,
                                                                     row.verdict)) + " |")
        lines.append("")
        for img in res.images:
            lines += [f"![{res.name}]({img})", ""]
        for note in res.notes:
            lines.append(f"* {note}")
        lines.append("")
    path = os.path.join(out_dir, "report.md")
    with open(path + ".tmp", "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines))
    os.replace(path + ".tmp", path)
    js = {"figure": figure, "scale": scale_name, "wall_s": wall, "versions": versions,
          "figures": {r.name: {"rows": [dataclasses.asdict(x) for x in r.rows], "numbers": r.numbers,
                               "images": r.images} for r in results}}
    with open(os.path.join(out_dir, "results.json.tmp"), "w", encoding="utf-8") as fh:
        json.dump(js, fh, indent=1, default=float)
    os.replace(os.path.join(out_dir, "results.json.tmp"), os.path.join(out_dir, "results.json"))
    return path

