"""`wpt sweep SPEC.toml`: many seeded scenarios (analysis/sweep_spec.py), flown in parallel on
local processes or a Dask cluster, one JSON line each as it finishes (a resumable record), then
a summary and a picture (analysis/sweep_summary.py)."""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import sys
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from wpt_service.cli.signals import StoppedBySignal
from wpt_service.cmdline.args import BadInputError, check_output, whole
from wpt_service.core.input_file import parse_json, path_problem

DESCRIPTION = """\
Fly every scenario of a specification (TOML: docs/sweep.md) and judge them: the
[sweep] table says how to sample (grid or random, seeded), the [scenario] table what
varies (missions, disturbance, current, start offsets, navigation errors, latency,
a varying current and disturbance, plant-scale mismatch). Each scenario's record is a
JSON line appended to --out as it finishes; run the same command again to resume (the
scenarios already in --out are skipped; a file another spec wrote is refused). Then a
summary (success rate, quantiles of mission time, cross-track, surge error,
saturation and w_hat error, the failures and the parameters they follow) goes to
--summary and a picture to --plot. Progress goes to standard error.
`wpt sweep --summary OUT.jsonl` (no spec) summarises and draws a sweep's records again,
flying nothing and changing nothing in OUT.jsonl. A spec whose [scenario] names arms
(controller = ["paper", "px4", "ardupilot", "pid"], vehicle = [...]) flies every draw
with every arm; --compare then sets the arms side by side, with each one's paired
difference from the paper's controller (OUT.compare.md, .json and .png).
Exit status: 0 the sweep is complete (whatever its success rate); 1 a scenario raised
an error; 2 a bad specification or argument (file, key and what is wrong); 130/143
stopped (resume with the same command)."""


def register(sub: Any) -> None:
    """`wpt sweep` on the command's subparsers."""
    p = sub.add_parser(
        "sweep",
        examples=(
            "wpt sweep sweeps/case_study.toml --limit 4  # 4 scenarios; the same command resumes",
        ),
        help="fly many seeded scenarios (a TOML specification) in parallel; summary and plot",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "spec",
        type=Path,
        nargs="?",
        default=None,
        help="the scenario specification (TOML, docs/sweep.md); omitted with --summary OUT.jsonl",
    )
    p.add_argument(
        "-o",
        "--out",
        type=Path,
        default=None,
        metavar="FILE.jsonl",
        help="the records, one JSON line per scenario (default out/SPEC.jsonl)",
    )
    p.add_argument(
        "--summary",
        type=Path,
        default=None,
        metavar="FILE.json|OUT.jsonl",
        help="the summary to write (default: --out with .summary.json); or, without a "
        "spec, the records of a sweep (OUT.jsonl) to summarise and draw again, to "
        "OUT.summary.json and OUT.sweep.png (or --plot), flying nothing",
    )
    p.add_argument(
        "--plot",
        type=Path,
        default=None,
        metavar="FILE.png",
        help="the picture (default: --out with .sweep.png: out/case_study.sweep.png for "
        "sweeps/case_study.toml, beside make demo's out/case_study.png, not over it)",
    )
    p.add_argument(
        "--workers",
        type=whole("--workers", 1, 1024),
        default=os.cpu_count() or 1,
        metavar="N",
        help="local processes (default: every core, here "
        f"{os.cpu_count()}); 1 flies in this process",
    )
    p.add_argument(
        "--dask",
        default=None,
        metavar="tcp://HOST:PORT",
        help="fly on the Dask cluster whose scheduler is here instead (every "
        "worker needs wpt installed, and the mission files at the same paths)",
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="the controller's, the estimator's and the guidance's settings for every "
        "scenario (the [controller], [estimator] and [guidance] sections of wpt's "
        "configuration: wpt config show); "
        "the records remember it, so a resume with another configuration is refused",
    )
    p.add_argument(
        "--limit",
        type=whole("--limit", 1, 10**9),
        default=None,
        metavar="N",
        help="fly at most N scenarios not yet in --out, then stop (resume later)",
    )
    p.add_argument(
        "--compare",
        action="store_true",
        help="set the spec's arms ([scenario] controller and vehicle) side by side: per "
        "vehicle and controller the completed flights, cross-track, mission time, effort "
        "and saturation, and each arm's paired difference from the paper's controller "
        "(median, 95 %% bootstrap interval, Wilcoxon p); to OUT.compare.md, "
        "OUT.compare.json and OUT.compare.png (docs/sweep.md)",
    )
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    records_given = args.summary is not None and args.summary.suffix == ".jsonl"
    if args.spec is None:
        if not records_given:
            raise BadInputError(
                "give a specification to fly (wpt sweep SPEC.toml), or the records of one "
                "flown to summarise again (wpt sweep --summary OUT.jsonl)"
            )
        return resummarise(args)
    if records_given:
        raise BadInputError(
            f"--summary {args.summary}: records (.jsonl) are summarised without a spec "
            "(wpt sweep --summary OUT.jsonl); with a spec, --summary is the FILE.json to write"
        )
    spec = _read_spec(args)
    out = args.out or Path("out") / f"{args.spec.stem}.jsonl"
    summary_path = args.summary or out.with_suffix(".summary.json")
    # not out/SPEC.png: `make demo` draws the case study's flight there
    plot_path = args.plot or out.with_suffix(".sweep.png")
    problem = path_problem(out)  # it is read back to resume: a FIFO would block
    if problem not in (None, "no such file"):
        raise BadInputError(f"--out {out}: {problem}")
    for path, what, suffixes, given in (
        (out, "--out", (".jsonl",), args.out),
        (summary_path, "--summary", (".json",), args.summary),
        (plot_path, "--plot", (".png", ".pdf", ".svg"), args.plot),
    ):
        check_output(path, what, suffixes, make_parents=given is None)  # out/ by default
    common, digest = sweep_settings(args.config, spec.common, spec.digest)
    scenarios = [{**s, "spec": digest} for s in spec.sample()]
    done = read_records(out, scenarios)
    todo = [s for s in scenarios if s["id"] not in done][: args.limit]
    print(f"wpt sweep: {args.spec}: {len(scenarios)} scenarios ({spec.sampling}), "
          f"{len(done)} already in {out}, {len(todo)} to fly", file=sys.stderr)  # fmt: skip
    prepare_kernels(args)
    try:
        errors = fly_all(todo, common, out, args)
    except StoppedBySignal as exc:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the count below, then one clean stop
        kept = len(read_records(out, scenarios))
        print(f"wpt sweep: stopped by {exc}: {kept} of {len(scenarios)} scenarios flown, "
              f"kept in {out}; the same command resumes", file=sys.stderr)  # fmt: skip
        raise
    records = sorted(read_records(out, scenarios).values(), key=lambda r: r["id"])
    if len(records) < len(scenarios):
        print(f"wpt sweep: {len(records)} of {len(scenarios)} flown; run again to resume",
              file=sys.stderr)  # fmt: skip
    if errors:
        return 1
    code = report(records, summary_path, plot_path, f"wpt sweep {args.spec}")
    if args.compare and records:
        report_comparison(records, out, spec.vehicle)
    return code


def _read_spec(args: argparse.Namespace) -> Any:
    """The specification, read and checked, its vehicles and missions loaded (BadInputError:
    file, key and what is wrong); with --compare it must name controllers to compare."""
    from wpt_service.analysis.scenario import preflight
    from wpt_service.analysis.sweep_spec import SpecError, read_spec

    try:
        spec = read_spec(args.spec)
        preflight(spec)
    except SpecError as exc:
        raise BadInputError(str(exc)) from None
    if args.compare and "controller" not in dict(spec.arms):
        raise BadInputError(
            f"--compare: {args.spec} names no controllers to compare: give [scenario] "
            'controller = ["paper", "px4", "ardupilot", "pid"] (or some of them)'
        )
    return spec


def prepare_kernels(args: argparse.Namespace) -> None:
    """The kernels' cache made fresh before any worker loads it: stale kernels forgotten,
    and, when some kernel is not in the cache (or this process flies, --workers 1, or a Dask
    cluster's workers may share this machine's cache), compiled or loaded here first. A warm
    cache and local workers: nothing loaded here (each worker loads what it flies)."""
    from wpt_service.cmdline.warmup import (
        cache_dir,
        cache_is_cold,
        forget_stale_kernels,
        sources_digest,
        stderr_notifier,
        warm_up,
    )

    forget_stale_kernels(cache_dir(), sources_digest())
    if cache_is_cold() or args.workers == 1 or args.dask:
        warm_up("all", stderr_notifier("wpt sweep"))


#: the sections of wpt's configuration a sweep's --config may set
SWEEP_SECTIONS = ("controller", "estimator", "guidance")


def sweep_settings(
    config: Path | None, common: dict[str, Any], digest: str
) -> tuple[dict[str, Any], str]:
    """The scenarios' shared settings with --config's [controller], [estimator] and
    [guidance] (their overrides of the defaults), and the records' digest: the spec's, with
    the settings' own when a configuration changes anything."""
    if config is None:
        return common, digest
    from dataclasses import fields

    from wpt_service.cli.config import (
        SETTINGS,
        controller_config,
        estimator_settings,
        read_config_file,
        resolve,
    )
    from wpt_service.core.controller import default_config
    from wpt_service.core.model import load_vehicle

    given = read_config_file(config)
    elsewhere = [k for k in given if k.split(".")[0] not in SWEEP_SECTIONS]
    if elsewhere:
        raise BadInputError(
            f"{config}: {elsewhere[0]} does not apply to a sweep (only [controller], "
            "[estimator] and [guidance] do; the spec's [sweep] table sets the rate and the "
            "duration)"
        )
    conf = resolve(argparse.Namespace(config=config))
    veh = load_vehicle(common["vehicle"])
    cfg, base = controller_config(conf, veh), default_config(veh)
    controller = {
        f.name: getattr(cfg, f.name)
        for f in fields(cfg)
        if getattr(cfg, f.name) != getattr(base, f.name)
    }
    defaults = resolve(argparse.Namespace())
    default = estimator_settings(defaults)
    estimator = {k: v for k, v in estimator_settings(conf).items() if default.get(k) != v}
    # [guidance]: each key a keyword of the scenarios' flight (analysis.scenario._mission)
    guidance = {
        s.name: conf[s.key]
        for s in SETTINGS
        if s.section == "guidance" and conf[s.key] != defaults[s.key]
    }
    if not controller and not estimator and not guidance:
        return common, digest
    settings: dict[str, Any] = {"controller": controller, "estimator": estimator}
    if guidance:  # (absent otherwise: the digests of configurations without one unchanged)
        settings["guidance"] = guidance
    key = hashlib.sha256(repr(sorted(settings.items())).encode()).hexdigest()[:8]
    return {**common, **settings}, f"{digest}+{key}"


#: a resume file's line longer than this is not a record (one is about 1 kB)
MAX_RECORD_BYTES = 64 * 1024


def resummarise(args: argparse.Namespace) -> int:
    """`wpt sweep --summary OUT.jsonl`: the summary and the picture of records already
    flown, read as strictly as a resume reads them (but against no spec), OUT untouched."""
    given = (("--out", args.out), ("--dask", args.dask), ("--config", args.config),
             ("--limit", args.limit))  # fmt: skip
    flying = [flag for flag, value in given if value is not None]
    if flying:
        raise BadInputError(
            f"{flying[0]} flies scenarios; --summary OUT.jsonl without a spec flies nothing"
        )
    records_path: Path = args.summary
    problem = path_problem(records_path)
    if problem is not None:
        raise BadInputError(f"--summary {records_path}: {problem} (expected a sweep's records)")
    summary_path = records_path.with_suffix(".summary.json")
    plot_path = args.plot or records_path.with_suffix(".sweep.png")
    check_output(summary_path, "the summary", (".json",), make_parents=False)
    check_output(plot_path, "--plot", (".png", ".pdf", ".svg"), make_parents=False)
    records = sorted(read_records(records_path, None).values(), key=lambda r: r["id"])
    if not records:
        raise BadInputError(f"{records_path}: no records: nothing to summarise")
    code = report(records, summary_path, plot_path, f"wpt sweep {records_path} (again)")
    if args.compare:
        report_comparison(records, records_path, "the spec's vehicle")
    return code


def report_comparison(records: list[dict[str, Any]], out: Path, vehicle: str) -> None:
    """--compare: the arms side by side (analysis/comparison.py), printed and written beside
    the records: OUT.compare.md, OUT.compare.json, OUT.compare.png."""
    from wpt_service.analysis.comparison import compare, comparison_table, plot_comparison

    paths = {k: out.with_suffix(f".compare.{k}") for k in ("md", "json", "png")}
    for path in paths.values():
        check_output(path, "--compare", (path.suffix,), make_parents=False)
    comp = compare(records, vehicle)
    table = comparison_table(comp)
    paths["md"].write_text(table + "\n")
    paths["json"].write_text(json.dumps(comp, indent=2) + "\n")
    plot_comparison(paths["png"], records, comp, vehicle)
    print(table)
    print(f"wrote {paths['md']}, {paths['json']} and {paths['png']}")


def read_records(out: Path, scenarios: list[dict[str, Any]] | None) -> dict[int, dict[str, Any]]:
    """The records already in `out` by id (none if it does not exist), read strictly.

    A record is this sweep's when its id, seed, params and spec digest are those of the
    scenario with its id, and its result is whole (RESULT_KEYS, or a refused plant). A file
    with any other line is refused and left as it is; only then is a last line cut by a stop
    (no newline) removed, to be flown again. With `scenarios` None (summarising again) the
    records must share one digest, and nothing is removed: a cut last line is left out."""
    problem = path_problem(out)
    if problem == "no such file":
        return {}
    if problem is not None:
        raise BadInputError(f"--out {out}: {problem}")
    records: dict[int, dict[str, Any]] = {}
    cut_at: int | None = None
    offset = 0
    with out.open("rb") as f:
        for n, raw in enumerate(iter(lambda: f.readline(MAX_RECORD_BYTES + 1), b""), 1):
            if not raw.endswith(b"\n") and len(raw) <= MAX_RECORD_BYTES:
                cut_at = offset  # the last line, cut by a stop
                break
            offset += len(raw)
            if not raw.strip():
                continue
            rec = _record(raw, n, out, scenarios)
            if rec["id"] in records:
                raise BadInputError(f"{out}: line {n}: scenario {rec['id']} is recorded twice")
            if scenarios is None and records:
                _same_digest(rec, next(iter(records.values())), f"{out}: line {n}")
            records[rec["id"]] = rec
    if cut_at is not None:
        _cut_line(out, cut_at, bool(records), remove=scenarios is not None)
    return records


def _same_digest(rec: dict[str, Any], first: dict[str, Any], where: str) -> None:
    if rec["spec"] != first["spec"]:
        raise BadInputError(
            f"{where}: written by another specification (digest {rec['spec']!r}, the first "
            f"line's {first['spec']!r})"
        )


def _cut_line(out: Path, cut_at: int, any_records: bool, remove: bool) -> None:
    """A last line cut short by a stop: removed to be flown again (`remove`, after every
    other line proved the file this sweep's), or, when only summarising, left out."""
    if not remove:
        print(f"wpt sweep: {out}: its last line is cut short (a stopped sweep): left out",
              file=sys.stderr)  # fmt: skip
        return
    if not any_records:
        raise BadInputError(
            f"{out}: its only line is cut short, so nothing shows it is this sweep's "
            "records: delete it to start again"
        )
    with out.open("rb+") as f:
        f.truncate(cut_at)


def _record(
    raw: bytes, n: int, out: Path, scenarios: list[dict[str, Any]] | None
) -> dict[str, Any]:
    """One line of a resume file as this sweep's record (or, with `scenarios` None, as any
    sweep's), or BadInputError naming the line."""

    where = f"{out}: line {n}"
    if len(raw) > MAX_RECORD_BYTES:
        raise BadInputError(f"{where}: longer than {MAX_RECORD_BYTES} bytes: not a sweep record")
    try:
        rec = parse_json(raw.decode("utf-8"), where, BadInputError, lines=False)
    except UnicodeDecodeError:
        raise BadInputError(f"{where}: not UTF-8: not a sweep record") from None
    if not isinstance(rec, dict) or not {"id", "seed", "params", "spec", "result"} <= set(rec):
        raise BadInputError(f"{where}: not a sweep record (id, seed, params, spec, result)")
    rid = rec["id"]
    if scenarios is None:
        if isinstance(rid, bool) or not isinstance(rid, int) or not 0 <= rid < 10**9:
            raise BadInputError(f"{where}: id {rid!r} is not a scenario's (a whole number >= 0)")
        return _whole_result(rec, where)
    digest = scenarios[0]["spec"] if scenarios else None
    if rec["spec"] != digest:
        raise BadInputError(
            f"{out}: written by another specification or --config (digest {rec['spec']!r}, "
            f"this one {digest}): give another --out, or delete it to start again"
        )
    if isinstance(rid, bool) or not isinstance(rid, int) or not 0 <= rid < len(scenarios):
        raise BadInputError(
            f"{where}: id {rid!r} is not one of this sweep's (0 to {len(scenarios) - 1})"
        )
    mine = scenarios[rid]
    if rec["seed"] != mine["seed"] or rec["params"] != mine["params"]:
        raise BadInputError(
            f"{where}: scenario {rid}'s seed or parameters differ from the specification's"
        )
    return _whole_result(rec, where)


def _whole_result(rec: dict[str, Any], where: str) -> dict[str, Any]:
    """The record, if its result holds every key a flight's has (or is a refused plant)."""
    from wpt_service.analysis.scenario import RESULT_KEYS

    result = rec["result"]
    refused = isinstance(result, dict) and set(result) == {"complete", "refused"}
    if not isinstance(result, dict) or not (refused or set(RESULT_KEYS) <= set(result)):
        raise BadInputError(f"{where}: scenario {rec['id']}'s result is incomplete")
    if not isinstance(rec["params"], dict):
        raise BadInputError(f"{where}: scenario {rec['id']}'s params are not a table")
    return rec


def _quiet_worker() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the sweep


def _local(todo: list[dict], common: dict, workers: int) -> Iterator[dict[str, Any]]:
    from wpt_service.analysis.scenario import run_scenario

    if workers == 1:
        for s in todo:
            yield run_scenario(s, common)
        return
    with ProcessPoolExecutor(workers, get_context("spawn"), initializer=_quiet_worker) as pool:
        futures = [pool.submit(run_scenario, s, common) for s in todo]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            for fut in futures:
                fut.cancel()


def _dask(todo: list[dict], common: dict, address: str) -> Iterator[dict[str, Any]]:
    from distributed import Client
    from distributed import as_completed as dask_completed

    from wpt_service.analysis.scenario import run_scenario

    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise BadInputError(f"--dask {address}: no Dask scheduler there ({exc})") from None
    with client:
        futures = client.map(run_scenario, todo, common=common, pure=False)
        try:
            for fut in dask_completed(futures):
                yield fut.result()
        finally:
            client.cancel(futures)


def fly_all(todo: list[dict], common: dict, out: Path, args: argparse.Namespace) -> int:
    """Fly the scenarios, appending each record to `out` as it comes; returns the errors."""
    out.parent.mkdir(parents=True, exist_ok=True)
    source = _dask(todo, common, args.dask) if args.dask else _local(todo, common, args.workers)
    t0, last, ok, n, errors = time.perf_counter(), 0.0, 0, 0, 0
    with out.open("a") as f:
        while True:
            try:
                rec = next(source)
            except StopIteration:
                break
            except (BadInputError, KeyboardInterrupt):
                raise
            except Exception as exc:  # a scenario that raised: said, not recorded
                errors += 1
                print(f"wpt sweep: a scenario failed: {type(exc).__name__}: {exc}", file=sys.stderr)
                continue
            f.write(json.dumps(rec, sort_keys=True) + "\n")
            f.flush()
            n, ok = n + 1, ok + bool(rec["result"]["complete"])
            now = time.perf_counter()
            if now - last >= 2.0 or n == len(todo):
                last = now
                rate = n / (now - t0) * 60.0
                left = (len(todo) - n) / rate if rate > 0 else 0.0
                print(f"wpt sweep: {n}/{len(todo)} flown, {ok} complete, {rate:.0f}/min, "
                      f"about {left:.1f} min left", file=sys.stderr)  # fmt: skip
    return errors


def report(
    records: list[dict[str, Any]], summary_path: Path, plot_path: Path, title: str = ""
) -> int:
    from wpt_service.analysis.sweep_summary import plot_sweep, summarize_sweep

    if not records:
        print("wpt sweep: no scenario flown yet: no summary", file=sys.stderr)
        return 0
    summary = summarize_sweep(records)
    summary_path.write_text(json.dumps(summary, indent=2) + "\n")
    plot_sweep(plot_path, records, summary, title)
    print(f"success {summary['complete']}/{summary['scenarios']} ({summary['success_rate']:.1%})")
    for metric, q in summary["quantiles"].items():
        if q is not None:
            p5, p50, p95, top = q["p5"], q["p50"], q["p95"], q["p100"]
            print(f"  {metric:<22} p5 {p5:<9g} p50 {p50:<9g} p95 {p95:<9g} max {top:g}")
    for kind, count in summary["failures"].items():
        print(f"  failed: {count} x {kind}")
    for d in summary["failure_drivers"][:3]:
        print(f"  failures follow {d['parameter']}: {d['failure_rate_low_third']:.0%} in its "
              f"lowest third, {d['failure_rate_high_third']:.0%} in its highest")  # fmt: skip
    print(f"wrote {summary_path} and {plot_path}")
    return 0
