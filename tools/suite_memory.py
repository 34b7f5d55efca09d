"""Summarise the test suite's memory log (``JAXDELAY_TEST_MEMLOG=DIR python -m pytest ...``, tests/conftest.py).

Prints, per worker, the resident memory at the end and its peak, then the test modules that grew the resident
memory the most (the sum of after − before over their tests) and the tests with the highest peaks.

    JAXDELAY_TEST_MEMLOG=/tmp/memlog python -m pytest -q -n 2 && python tools/suite_memory.py /tmp/memlog
"""
from __future__ import annotations

import argparse
import collections
from pathlib import Path


def read(folder: Path):
    rows = []
    for path in sorted(folder.glob("*.tsv")):
        for line in path.read_text(encoding="utf-8").splitlines():
            nodeid, before, after, peak, maps, seconds, *compiles = line.split("\t")
            count, compile_s = (int(compiles[0]), float(compiles[1])) if compiles else (0, 0.0)
            rows.append((path.stem, nodeid, int(before), int(after), int(peak), int(maps), float(seconds), count,
                         compile_s))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--top", type=int, default=15)
    args = ap.parse_args(argv)
    rows = read(args.folder)
    if not rows:
        raise SystemExit(f"{args.folder}: no *.tsv memory log")
    print("worker  tests  last MiB  peak MiB  maps  seconds  compilations  compile s")
    for worker in sorted({r[0] for r in rows}):
        mine = [r for r in rows if r[0] == worker]
        print(f"{worker:6s} {len(mine):6d} {mine[-1][3]:9d} {max(r[4] for r in mine):9d} {mine[-1][5]:5d} "
              f"{sum(r[6] for r in mine):8.0f} {sum(r[7] for r in mine):13d} {sum(r[8] for r in mine):10.0f}")
    growth, seconds, compile_s = collections.Counter(), collections.Counter(), collections.Counter()
    for r in rows:
        module = r[1].split("::")[0]
        growth[module] += r[3] - r[2]
        seconds[module] += r[6]
        compile_s[module] += r[8]
    print("\nmodules that grew the resident memory most (MiB, seconds):")
    for module, mib in growth.most_common(args.top):
        print(f"{mib:7d} {seconds[module]:7.0f}  {module}")
    print("\nslowest modules (seconds, of them compiling, module):")
    for module, sec in seconds.most_common(args.top):
        print(f"{sec:7.0f} {compile_s[module]:7.0f}  {module}")
    print("\nhighest peaks (MiB above the test's start, peak MiB, test):")
    for r in sorted(rows, key=lambda r: r[4] - r[2], reverse=True)[: args.top]:
        print(f"{r[4] - r[2]:7d} {r[4]:7d}  {r[1]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
