"""The ``jaxsph`` command.

Each subcommand lives in its own module, which provides ``add_arguments(parser)`` and
``main(args) -> int``; this file only dispatches and turns boundary errors into one-line
messages with a non-zero exit status (2 for bad input, 3 for an unstable run or a
NaN/overflow, e.g. a calibration whose loss or gradient became non-finite).

Only the chosen subcommand's module is imported, and jax only once a subcommand is given, so
``jaxsph --help`` and ``jaxsph --version`` start fast. The global options ``--x64`` and
``--quiet`` may stand before or after the subcommand.

Default output locations, one rule for every command: ``--out`` says where; without it a
command writes ``out/<name>`` in the folder of the file it reads (``run``: ``out/<config
stem>.h5``; ``calibrate``: ``out/<campaign name>/`` unless the campaign's ``[output] dir``
says otherwise; ``sweep``: ``out/<config stem>/``), and ``reproduce``, which reads no file,
writes ``out/<FIGURE>/`` in the current folder.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from jaxsph import __version__, process
from jaxsph.errors import ConfigError, InputError, UnstableRunError

DESCRIPTION = "Differentiable SPH simulator of magnetic colloidal rollers and spinners, written in JAX."
X64_HELP = "run in float64 (default float32)"
QUIET_HELP = "no progress bar and no information lines (results and errors are still printed)"
EPILOG = "Each command's own options and an example: jaxsph COMMAND --help."
EXAMPLES = {  # the epilog of each subcommand's help (piv writes its own examples)
    "run": "jaxsph run examples/taylor_green_2d.toml --out tg.h5 --set time.t_end=0.1",
    "validate": "jaxsph validate couette --set n=12",
    "calibrate": "jaxsph calibrate calibrate/rollers_vortex.toml --out fit/",
    "sweep": "jaxsph sweep calibrate/sweep_rollers.toml --grid f=10,20 --grid H0=25,50",
    "reproduce": "jaxsph reproduce fig7 --scale small",
    "export": "jaxsph export run.h5 --to vtu",
}

SUBCOMMANDS = {
    "run": ("jaxsph.driver", "run a simulation from a TOML config, writing HDF5 output"),
    "validate": ("jaxsph.validation", "run a named validation case and print its error metrics"),
    "calibrate": ("jaxsph.calibration", "fit model parameters to PIV data (a calibrate/*.toml campaign)"),
    "sweep": ("jaxsph.sweep", "vmapped sweep of the reduced model over (f, H0)"),
    "reproduce": ("jaxsph.reproduce", "run a paper figure's case (fig2 ... fig11) and write a Markdown report"),
    "piv": ("jaxsph.analysis.piv.cli", "inspect PIV exports and turn them into velocity profiles"),
    "export": ("jaxsph.export", "convert a run's HDF5 output to VTU or CSV"),
}


def build_parser(command=None) -> argparse.ArgumentParser:
    """The parser; only ``command``'s module is imported (keeps start-up fast and robust)."""
    parser = argparse.ArgumentParser(prog="jaxsph", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("--version", action="version", version=f"jaxsph {__version__}")
    parser.add_argument("--x64", action="store_true", help=X64_HELP)
    parser.add_argument("--quiet", action="store_true", help=QUIET_HELP)
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text,
                           epilog=f"example: {EXAMPLES[name]}" if name in EXAMPLES else None)
        # also accepted after the subcommand; SUPPRESS keeps a top-level flag when it is absent here
        p.add_argument("--x64", action="store_true", default=argparse.SUPPRESS, help=X64_HELP)
        p.add_argument("--quiet", action="store_true", default=argparse.SUPPRESS, help=QUIET_HELP)
        if name == command:
            importlib.import_module(module).add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def compilation_cache_dir():
    """Directory of the persistent XLA compilation cache the command uses, or None (off).

    ``JAXSPH_CACHE_DIR`` names it (an empty value switches the cache off); by default it is
    ``$XDG_CACHE_HOME/jaxsph/xla`` (``~/.cache/jaxsph/xla``). A ``JAX_COMPILATION_CACHE_DIR``
    the user set already is left to jax. Compilations over a second are stored (keyed by the
    program, jax version and flags), so a repeated command loads them: the bundled
    calibration takes ~19 s end to end the first time and ~9 s after on 2 cores.
    """
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return None
    d = os.environ.get("JAXSPH_CACHE_DIR")
    if d is None:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        d = os.path.join(base, "jaxsph", "xla")
    if not d:
        return None
    try:
        os.makedirs(d, exist_ok=True)
    except OSError:  # read-only home, say: run without the cache
        return None
    return d if os.access(d, os.W_OK) else None


def _configure_jax(cache, x64):
    """Point jax at the compilation cache directory (None: leave it) and switch float64 on.

    Before jax is imported this sets the environment variables jax reads at import
    (``JAX_COMPILATION_CACHE_DIR``, ``JAX_ENABLE_X64``), so that ``--help`` and ``--dry-run``
    never load jax; once it is imported (``main`` called from Python), its config.
    """
    if cache is None and not x64:
        return
    if "jax" not in sys.modules:
        if cache is not None:
            os.environ["JAX_COMPILATION_CACHE_DIR"] = cache
        if x64:
            os.environ["JAX_ENABLE_X64"] = "1"
        return
    import jax

    if cache is not None:
        jax.config.update("jax_compilation_cache_dir", cache)
    if x64:
        jax.config.update("jax_enable_x64", True)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # malloc thresholds and one OpenBLAS thread (jaxsph.process); before any import that
    # could load scipy's OpenBLAS
    process.configure()
    command = next((a for a in argv if not a.startswith("-")), None)
    if command in SUBCOMMANDS:  # jax settings before the subcommand's module (and jax) is imported
        _configure_jax(cache=compilation_cache_dir(), x64="--x64" in argv)
    parser = build_parser(command if command in SUBCOMMANDS else None)
    args = parser.parse_args(argv)
    mod = importlib.import_module(args._module)
    try:
        return int(mod.main(args) or 0)
    except (ConfigError, InputError) as exc:
        print(f"jaxsph {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except UnstableRunError as exc:
        print(f"jaxsph {args.command}: unstable: {exc}", file=sys.stderr)
        return 3
    except FloatingPointError as exc:  # NaN/Inf in a fit or a jax_debug_nans check
        lines = str(exc).strip().splitlines() or ["non-finite value"]
        print(f"jaxsph {args.command}: non-finite: {lines[0]}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print(f"jaxsph {args.command}: interrupted", file=sys.stderr)
        return 130
    except MemoryError as exc:  # numpy's "Unable to allocate ..." past the estimates
        print(f"jaxsph {args.command}: error: out of memory ({' '.join(str(exc).split())[:200]}); lower the "
              f"problem size (--dry-run shows the estimate)", file=sys.stderr)
        return 2
    except BrokenPipeError:  # stdout closed early (`jaxsph run ... --dry-run | head`): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
