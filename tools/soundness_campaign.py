"""The soundness campaign of ``jaxdelay bench --section soundness``, split over processes.

    python tools/soundness_campaign.py --count 1000 --workers 2 --design-every 9 --out campaign/
    python tools/soundness_campaign.py --loop --count 40 --workers 1 --design-every 5 --out campaign-loop/
    python tools/soundness_campaign.py --loop --conditions free-matrix --count 12 --workers 1 --design-every 3 --out fm/
    python tools/soundness_campaign.py --loop --count 12 --workers 1 --design-every 1 --design-max-iter 4 \
        --design-seconds 60 --out campaign-loop-dof/      # DOF designs included, each capped
    python tools/soundness_campaign.py --loop --first 10 --count 8 --workers 1 --design-every 1 --designs dof \
        --design-max-iter 4 --design-seconds 100 --out campaign-loop-dof2/   # designs on DOF plants only

The plants are cut into chunks of ``--chunk`` (:func:`benchmarks.sections.soundness.campaign` with
``start``), so the cases are those of one serial run; each chunk writes ``part-k.json`` (tallies
and false cases) and ``part-k.log`` (one line per plant, flushed), and the merged line is printed
and written to ``summary.json``. A finished chunk is not rerun: an interrupted campaign resumes.
A chunk that stops making progress (``--stall`` seconds without a finished plant) is killed and
rerun; the kills are counted in the summary and in ``hangs.json``.
Workers run without XLA's intra-op pool, as the jaxdelay program does (jaxdelay/_xla.py).
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from jaxdelay import _xla  # noqa: E402  (before JAX loads, here and in the spawned workers)

_xla.configure_program()


def _part(args):
    k, start, count, design_every, out, loop, only, design_max_iter, design_seconds, design_kinds = args
    _xla.configure_program()
    import jax

    jax.config.update("jax_enable_x64", True)
    from benchmarks.sections.soundness import campaign

    log = open(Path(out) / f"part-{k}.log", "w", buffering=1)
    t0 = time.perf_counter()
    res = campaign(count, design_every=design_every, start=start, log=lambda s: print(s, file=log), loop=loop,
                   only=only, design_max_iter=design_max_iter, design_seconds=design_seconds, design_kinds=design_kinds)
    res["wall_s"] = time.perf_counter() - t0
    for t in res["tallies"].values():
        t["covered"] = sorted(t["covered"])
    (Path(out) / f"part-{k}.json").write_text(json.dumps(res, default=float))
    return res


def merge(parts):
    from benchmarks.sections.soundness import line

    out = {}
    for kind in ("fixed", "design"):
        ts = [p["tallies"][kind] for p in parts]
        out[kind] = {"tried": sum(t["tried"] for t in ts), "certified": sum(t["certified"] for t in ts),
                     "false": sum(t["false"] for t in ts), "max_norm_ratio": max((t["max_norm_ratio"] for t in ts), default=0.0),
                     "max_sim_ratio": max((t["max_sim_ratio"] for t in ts), default=0.0), "wall_s": sum(t["wall_s"] for t in ts),
                     "fine_dt": sum(t.get("fine_dt", 0) for t in ts), "errors": sum(t.get("errors", 0) for t in ts),
                     "timed_out": sum(t.get("timed_out", 0) for t in ts),
                     "covered": sorted(set().union(*(t["covered"] for t in ts)))}
        out[kind]["line"] = line(out[kind], kind) + f"; covered {', '.join(out[kind]['covered'])}"
    out["false_cases"] = [f for p in parts for f in p["false_cases"]]
    out["errors"] = [e for p in parts for e in p.get("errors", [])]
    return out


def _run_chunks(jobs, workers, out, stall_s, retries=3):
    """Run the chunks in spawned processes, ``workers`` at a time, with a watchdog.

    A chunk whose log has not grown for ``stall_s`` seconds is killed and rerun from its start
    (its cases are deterministic): a wedged worker (such as jaxlib 0.10's ``ParallelBatchMap`` deadlock
    before jaxdelay/batched/lapack.py routed the batched LAPACK calls) would stop the campaign.
    Every kill is recorded and reported; a chunk that stalls ``retries`` times is given up.
    """
    ctx = mp.get_context("spawn")
    pending, running, parts, hangs = list(jobs), {}, [], []
    tries = {job[0]: 0 for job in jobs}
    while pending or running:
        while pending and len(running) < workers:
            job = pending.pop(0)
            proc = ctx.Process(target=_part, args=(job,))
            proc.start()
            running[job[0]] = (proc, job, time.monotonic())
        time.sleep(2.0)
        for k, (proc, job, started) in list(running.items()):
            log = Path(out) / f"part-{k}.log"
            last = max(started, log.stat().st_mtime - time.time() + time.monotonic()) if log.exists() else started
            if not proc.is_alive():
                del running[k]
                f = Path(out) / f"part-{k}.json"
                if proc.exitcode == 0 and f.exists():
                    parts.append(json.loads(f.read_text()))
                else:
                    hangs.append({"chunk": k, "kind": f"exit {proc.exitcode}"})
                    tries[k] += 1
                    if tries[k] < retries:
                        pending.append(job)
            elif time.monotonic() - last > stall_s:
                lines = log.read_text().count("\n") if log.exists() else 0
                proc.kill()
                proc.join()
                del running[k]
                hangs.append({"chunk": k, "kind": f"stalled {stall_s:.0f} s", "plants_done": lines})
                print(f"chunk {k}: no progress for {stall_s:.0f} s after {lines} plants; killed, "
                      f"{'rerun' if tries[k] + 1 < retries else 'given up'}", file=sys.stderr, flush=True)
                tries[k] += 1
                if tries[k] < retries:
                    pending.append(job)
    return parts, hangs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--design-every", type=int, default=9, help="odd, so that designs alternate SOF and DOF")
    ap.add_argument("--chunk", type=int, default=25, help="plants per chunk (the unit of resumption)")
    ap.add_argument("--stall", type=float, default=1200.0,
                    help="seconds without a finished plant after which a chunk is killed and rerun")
    ap.add_argument("--out", type=Path, default=Path("campaign"))
    ap.add_argument("--loop", action="store_true",
                    help="plants with a delay in the loop (delayed measurement / delayed input, n up to 6)")
    ap.add_argument("--conditions", default=None,
                    help="comma-separated condition families to use (e.g. free-matrix); default every registered one")
    ap.add_argument("--design-max-iter", type=int, default=10, help="descent iterations of each design")
    ap.add_argument("--design-seconds", type=float, default=None,
                    help="wall-time allowance of each design, checked at its progress reports (a design stopped "
                         "there counts as tried, not certified, and is tallied as stopped)")
    ap.add_argument("--designs", choices=("all", "dof"), default="all", help="dof: designs on the DOF plants only")
    ap.add_argument("--first", type=int, default=0, help="the first plant (plants first … first + count − 1)")
    a = ap.parse_args(argv)
    only = None if a.conditions is None else tuple(a.conditions.split(","))
    if only is not None:
        from jaxdelay.lmi.conditions import families

        unknown = sorted(set(only) - set(families()))
        if unknown:
            print(f"--conditions: unknown famil{'ies' if len(unknown) > 1 else 'y'} {', '.join(unknown)}; expected some "
                  f"of {', '.join(sorted(families()))}", file=sys.stderr)
            return 2
    a.out.mkdir(parents=True, exist_ok=True)
    bounds = list(range(a.first, a.first + a.count, a.chunk)) + [a.first + a.count]
    jobs, parts = [], []
    for k in range(len(bounds) - 1):
        f = a.out / f"part-{k}.json"
        if f.exists():
            parts.append(json.loads(f.read_text()))
        else:
            jobs.append((k, bounds[k], bounds[k + 1] - bounds[k], a.design_every, str(a.out), a.loop, only,
                         a.design_max_iter, a.design_seconds, a.designs))
    t0 = time.perf_counter()
    new, hangs = _run_chunks(jobs, max(1, a.workers), a.out, a.stall)
    hangs_file = a.out / "hangs.json"
    hangs = (json.loads(hangs_file.read_text()) if hangs_file.exists() else []) + hangs
    hangs_file.write_text(json.dumps(hangs, indent=1))
    summary = merge(parts + new)
    summary["wall_s"] = time.perf_counter() - t0
    summary["hangs"] = hangs
    summary["chunks_missing"] = len(bounds) - 1 - len(parts) - len(new)
    (a.out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    for kind in ("fixed", "design"):
        print(summary[kind]["line"])
    print(f"false cases: {len(summary['false_cases'])}; errors: {len(summary['errors'])}; "
          f"stalled or failed chunk runs (killed and rerun): {len(hangs)}; chunks missing: {summary['chunks_missing']}; "
          f"wall {summary['wall_s']:.0f} s with {a.workers} workers")
    return 1 if summary["false_cases"] or summary["chunks_missing"] else 0


if __name__ == "__main__":
    sys.exit(main())
