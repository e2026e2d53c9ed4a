"""What every benchmark and experiment script does with its result: print it as JSON, and write it to a file."""

from __future__ import annotations

import json
import os
import platform


def machine() -> dict:
    """The machine fields every report carries."""
    return {"machine": platform.processor() or platform.machine(), "cpu_count": os.cpu_count()}


def emit(report: dict, path: str | None) -> None:
    """Print ``report`` as indented JSON on stdout and, if ``path`` is given, write it there too."""
    text = json.dumps(report, indent=2)
    print(text)
    if path:
        with open(path, "w") as f:
            f.write(text + "\n")
