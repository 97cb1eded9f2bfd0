"""Run every benchmark module (`bench_*.py`, in name order), or those named on the command line."""

from __future__ import annotations

import importlib
import pkgutil
import sys

import benchmarks


def main(names: list[str]) -> None:
    """Import each `benchmarks.bench_*` module and call its `run()`."""
    found = sorted(m.name for m in pkgutil.iter_modules(benchmarks.__path__) if m.name.startswith("bench_"))
    chosen = [n for n in found if not names or any(part in n for part in names)]
    for name in chosen:
        print(f"== {name.removeprefix('bench_')} ==", flush=True)
        importlib.import_module(f"benchmarks.{name}").run()
        print(flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
