#!/usr/bin/env bash
# jaxsph's 3D fluid box beside PySPH's WCSPH, one after the other on the same cores; one JSON object
# on stdout (see benchmarks/compare_pysph.py for the cases and every field).
#
#   benchmarks/compare_pysph.sh [--repeats 3] [--steps 30] [--warmup 5] [--dx 0.03] [--threads N] [--out PATH]
#
# PySPH is not a dependency of jaxsph: the first run creates a virtual environment for it
# (PYSPH_VENV, default benchmarks/.pysph-venv) and installs the PySPH pre-release from the package
# index into it (pip builds it from source: a C compiler with OpenMP is needed, then and at run time,
# when PySPH compiles its generated code). jaxsph runs with JAXSPH_PYTHON (default: python3 on PATH,
# e.g. the project's activated virtual environment).
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
venv=${PYSPH_VENV:-$here/.pysph-venv}
jaxsph_python=${JAXSPH_PYTHON:-python3}

die() { echo "compare_pysph.sh: error: $*" >&2; exit 1; }

"$jaxsph_python" -c "import jaxsph" 2>/dev/null \
    || die "$jaxsph_python cannot import jaxsph; activate the project's environment or set JAXSPH_PYTHON"
command -v cc >/dev/null || command -v gcc >/dev/null \
    || die "no C compiler (cc or gcc) on PATH: PySPH needs one to build and to run; nothing was compared"

if ! "$venv/bin/python" -c "import pysph" 2>/dev/null; then
    echo "compare_pysph.sh: installing PySPH into $venv (a few minutes, once)" >&2
    python3 -m venv "$venv" || die "could not create the virtual environment $venv; nothing was compared"
    log="$venv/pip-install.log"
    if ! "$venv/bin/pip" install --pre pysph >"$log" 2>&1; then
        tail -n 20 "$log" >&2
        die "PySPH could not be installed into $venv (pip's log: $log); nothing was compared"
    fi
fi

exec "$jaxsph_python" "$here/compare_pysph.py" --pysph-python "$venv/bin/python" "$@"
