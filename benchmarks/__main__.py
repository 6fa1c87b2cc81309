"""Run every ``benchmarks/bench_*.py`` module's ``main()`` in turn.

    python -m benchmarks [--quick] [--only NAME ...]

A failing benchmark is reported (with its traceback) and the others still run;
the exit status is 1 if any failed. Each module's ``main(argv)`` receives
``["--quick"]`` or ``[]``.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
import time
import traceback
from pathlib import Path


def discover() -> list[str]:
    """Names (without the ``bench_`` prefix) of the benchmark modules, in alphabetical order."""
    here = Path(__file__).resolve().parent
    return sorted(m.name[len("bench_") :] for m in pkgutil.iter_modules([str(here)]) if m.name.startswith("bench_"))


def run_one(name: str, argv: list[str]) -> tuple[bool, float, str]:
    """Import and run one benchmark; returns (ok, wall seconds, failure summary)."""
    t0 = time.perf_counter()
    try:
        module = importlib.import_module(f"benchmarks.bench_{name}")
        main = getattr(module, "main", None)
        if not callable(main):
            return False, time.perf_counter() - t0, "module has no main()"
        rc = main(argv)
    except KeyboardInterrupt:
        raise
    except SystemExit as exc:  # argparse errors and explicit sys.exit(...)
        rc = exc.code
    except BaseException as exc:
        traceback.print_exc()
        return False, time.perf_counter() - t0, f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - t0
    if rc not in (None, 0):
        return False, wall, f"exit status {rc}"
    return True, wall, ""


def main(argv: list[str] | None = None) -> int:
    names = discover()
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="pass --quick to every benchmark (smaller sizes)")
    parser.add_argument("--only", nargs="+", metavar="NAME", choices=names, help=f"run only these ({', '.join(names)})")
    args = parser.parse_args(argv)
    selected = args.only or names
    bench_argv = ["--quick"] if args.quick else []
    results: list[tuple[str, bool, float, str]] = []
    for name in selected:
        print(f"\n===== bench_{name} {' '.join(bench_argv)}".rstrip() + " =====", flush=True)
        ok, wall, why = run_one(name, bench_argv)
        results.append((name, ok, wall, why))
        sys.stdout.flush()
    print("\n===== summary =====")
    for name, ok, wall, why in results:
        print(f"  bench_{name:<20s} {'ok    ' if ok else 'FAILED'} {wall:8.1f} s  {why}")
    return 0 if all(ok for _, ok, _, _ in results) else 1


if __name__ == "__main__":
    sys.exit(main())
