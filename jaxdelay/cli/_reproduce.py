"""``jaxdelay reproduce``: the paper's Tables 1–3, the paper's values beside ours."""
from __future__ import annotations

import click

from ..errors import InputError
from ._common import emit_json


def _progress(e):
    it = e.get("iteration") or 0
    phase = e.get("phase", "")
    if it % 10 == 0 or not phase.startswith("descent"):
        g = "" if e.get("gamma") is None else f" γ = {e['gamma']:.6g}"
        lam = "" if e.get("lambda") is None else f" λ = {e['lambda']:.4g}"
        click.echo(f"    [{phase}] iteration {it}{g}{lam}", err=True)


@click.command("reproduce")
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object with a list 'rows' (keys example, controller, condition, paper_gamma, paper_h_max, "
                   "paper_iterations, gamma, h_max, iterations, certified, lower_bound).")
@click.option("--example", type=click.Choice(["1", "2", "3"]), multiple=True, help="Only these examples (repeatable).")
@click.option("--controller", type=click.Choice(["sof", "dof"]), multiple=True, help="Only these controllers (repeatable).")
@click.option("--no-max-h", is_flag=True, help="Skip the largest-h_max searches (faster).")
@click.option("--condition", default=None, metavar="NAME",
              help="Also design every row under this stronger condition (wirtinger, bessel-legendre-N, free-matrix), warm-started "
                   "from our paper-condition design; adds its γ at the paper's h_max and h_max at the paper's γ. Slow.")
@click.option("--quiet", is_flag=True, help="No progress lines on stderr.")
@click.option("--out", "out", default=None, metavar="DIR",
              help="Write every certified result's certificate into DIR as its row completes (exE_CTRL_design.json, "
                   "exE_CTRL_max_h.json, and exE_CTRL_NAME.json, exE_CTRL_NAME_max_h.json with --condition NAME), "
                   "for jaxdelay verify paper:E FILE; a run stopped early keeps the rows it finished.")
@click.option("--markdown", is_flag=True,
              help="Print a Markdown document (the machine, this command line, the table with references) instead "
                   "of the text table: docs/results.md is written this way.")
@click.option("--bench", "bench_sections", multiple=True, metavar="SECTION",
              help="With --markdown: also run this jaxdelay bench section in the same process and add its table "
                   "(repeatable; e.g. published, batched, sweep).")
@click.option("--bench-quick", is_flag=True, help="With --bench: the sections' small --quick sizes.")
@click.option("--bench-sizes", "bench_sizes", default=None, metavar="N,N,...",
              help="With --bench: the grid sizes of the sections that take sizes (as jaxdelay bench --sizes).")
@click.option("--bench-from", "bench_from", default=None, metavar="FILE",
              help="With --markdown and no --bench: keep the benchmark sections of FILE (an earlier docs/results.md) "
                   "instead of running them; the header says where they come from.")
def command(as_json, example, controller, no_max_h, condition, quiet, out, markdown, bench_sections, bench_quick,
            bench_sizes, bench_from=None):
    """Reproduce Parlakci (2023) Tables 1–3: for each example and SOF/DOF, our certified γ at the
    paper's h_max, our largest certified h_max at the paper's γ, our iterations and time, and the
    lower bound on γ from the constant-delay H∞ norm of our loop. Every γ and h_max shown was
    verified exactly. Exit 0 when every row is certified, 1 otherwise."""
    from .. import reproduction as _reproduce

    if condition is not None:
        from ..lmi.conditions import PaperCondition, get_condition
        if condition in PaperCondition.names_accepted():
            raise InputError("--condition adds a stronger family (wirtinger, bessel-legendre-N, free-matrix); the paper's "
                             "conditions are the table itself", field="--condition")
        get_condition(condition, field="--condition")  # unknown names: one line, exit 2

    if bench_sections and not markdown:
        raise InputError("--bench adds tables to the --markdown document; give --markdown too", field="--bench")
    kept = None
    if bench_from is not None:
        if bench_sections or not markdown:
            raise InputError("--bench-from keeps the benchmarks of a --markdown document instead of running them: give "
                             "--markdown and no --bench", field="--bench-from")
        from . import _results
        kept = _results.kept_bench(bench_from)   # read before the designs: a bad file fails at once
    if bench_sizes is not None:
        from ._bench import _sizes
        try:
            bench_sizes = _sizes(None, None, bench_sizes)
        except InputError as e:
            raise InputError(e.message.replace("--sizes", "--bench-sizes"), field="--bench-sizes") from None
    if bench_sections:
        from ._common import load_benchmarks

        bench = load_benchmarks()
        avail = bench.available_sections()
        for s in bench_sections:
            if s not in avail:
                raise InputError(f"unknown section {s!r}; available: {', '.join(avail)}", field="--bench")
    rows = [r for r in _reproduce.PAPER_ROWS if (not example or str(r.example) in example)
            and (not controller or r.controller in controller)]

    folder = _out_folder(out)

    def done(o):
        if folder is not None:
            _save_row(folder, o, condition)
        if not quiet:
            click.echo(f"  γ = {o.gamma}, h_max = {o.h_max}, {o.design.iterations} iterations, {o.time:.1f} s", err=True)

    def start(row):
        from .. import _aot

        _aot.release_if_crowded()   # every row compiles for its own plant: keep clear of vm.max_map_count
        if not quiet:
            click.echo(f"example {row.example} {row.controller.upper()} ({row.condition}) ...", err=True)

    res = _reproduce.reproduce(rows, progress=None if quiet else _progress, max_h=not no_max_h, on_start=start, on_row=done,
                               condition=condition)
    if as_json:
        emit_json({"rows": [o.to_dict() for o in res]})
    elif markdown:
        click.echo(_markdown(res, bench_sections, bench_quick, quiet, bench_sizes, kept))
    else:
        click.echo(_reproduce.format_table(res))
    return 0 if all(o.certified for o in res) else 1


def _out_folder(out):
    """The ``--out`` folder, created (None without the option)."""
    if out is None:
        return None
    from pathlib import Path
    p = Path(out)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create the folder ({e.strerror})", str(p), "--out") from None
    return p


def _save_row(folder, o, condition) -> None:
    """The certificates of one finished row (each one verified exactly by the design that made it)."""
    from ..certificate import save_certificate

    stem = f"ex{o.paper.example}_{o.paper.controller}"
    parts = [("design", o.design), ("max_h", o.max_h)]
    if condition is not None:
        parts += [(condition, o.stronger), (f"{condition}_max_h", o.stronger_max_h)]
    for tag, r in parts:
        if r is not None and r.certified and r.certificate is not None:
            save_certificate(r.certificate, folder / f"{stem}_{tag}.json")


def _markdown(res, bench_sections, bench_quick, quiet, bench_sizes=None, kept=None) -> str:
    """The --markdown document: header, the paper's rows beside ours, then each --bench section (or the
    sections ``kept`` from an earlier file: (text, the note saying so))."""
    from . import _results, command_line

    parts = [_results.header(command_line(), "Results: the paper's examples and the benchmarks")]
    if kept is not None:
        parts += [kept[1], ""]
    parts += ["## The paper's Tables 1–3", "", _results.reproduce_markdown(res)]
    if kept is not None:
        parts += ["", kept[0]]
    if bench_sections:
        from ._common import load_benchmarks

        bench = load_benchmarks()

        progress = None if quiet else (lambda msg: click.echo(msg, err=True))
        rows = bench.run_sections(list(bench_sections), bench_sizes, bench_quick, progress)
        parts += ["", _results.BENCH_HEADING, "", _results.bench_sections_markdown(rows)]
    return "\n".join(parts) + "\n"
