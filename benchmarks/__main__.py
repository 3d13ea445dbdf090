"""Run the benchmarks and print their tables: `python -m benchmarks [NAME ...]`."""

from __future__ import annotations

import sys
import time

from benchmarks import (
    bench_controller,
    bench_fleet,
    bench_foxglove,
    bench_helms,
    bench_lockstep,
    bench_plant,
    bench_run,
    bench_secure,
    bench_startup,
    bench_sweep,
    bench_upload,
    bench_zenoh,
    profile_cycle,
    study_adaptation,
    study_autopilots,
    study_bad_links,
    study_corner,
    study_matrix,
    study_mismatch,
    study_turns,
)

SUITES = {
    "startup": bench_startup.main,
    "plant": bench_plant.main,
    "controller": bench_controller.main,
    "helms": bench_helms.main,
    "upload": bench_upload.main,
    "run": bench_run.main,
    "lockstep": bench_lockstep.main,
    "zenoh": bench_zenoh.main,
    "mismatch": study_mismatch.main,
    "autopilots": study_autopilots.main,
    "adaptation": study_adaptation.main,
    "corner": study_corner.main,
    "turns": study_turns.main,
    "matrix": study_matrix.main,
    "sweep": bench_sweep.main,
    "fleet": bench_fleet.main,
    "badlinks": study_bad_links.main,
    "secure": bench_secure.main,
    "foxglove": bench_foxglove.main,
    "profile": profile_cycle.main,
}


#: the suites whose main takes arguments, and the words they take besides numbers:
#: `python -m benchmarks fleet 64`, `python -m benchmarks profile fleet 48`
TAKES_ARGS = {
    "fleet": set(bench_fleet.LAYOUTS),
    "profile": {"fleet", "day"},
}


def main(argv: list[str]) -> int:
    if argv and argv[0] in ("-h", "--help"):
        takes = ", ".join(sorted(TAKES_ARGS))
        print(f"python -m benchmarks [NAME [ARG ...] ...]: run these benchmarks (default: all of "
              f"them), each printing its table and how long it took; {takes} "
              f"take arguments (fleet: layouts and sizes, e.g. fleet 64; profile: fleet N or "
              f"day). NAME: {', '.join(SUITES)}")  # fmt: skip
        return 0
    runs: list[tuple[str, list[str]]] = []
    for word in argv:
        taker = runs[-1][0] if runs and runs[-1][0] in TAKES_ARGS else None
        if taker is not None and (word.isdigit() or word in TAKES_ARGS[taker]):
            runs[-1][1].append(word)
        elif word in SUITES:
            runs.append((word, []))
        elif taker is not None:
            takes = ", ".join(sorted(TAKES_ARGS[taker]))
            print(f"benchmark {taker} takes numbers and {takes}, not '{word}'", file=sys.stderr)
            return 2
        else:
            print(f"unknown benchmark '{word}' (known: {', '.join(SUITES)})", file=sys.stderr)
            return 2
    if not argv:
        runs = [(name, []) for name in SUITES]
        listed = ", ".join(SUITES)
        print(f"benchmarks: all {len(runs)} ({listed}); each says how long it took "
              "(python -m benchmarks NAME runs one)\n")  # fmt: skip
    start = time.monotonic()
    for name, args in runs:
        t0 = time.monotonic()
        if args:
            SUITES[name](args)  # type: ignore[call-arg]
        else:
            SUITES[name]()
        print(f"({name}: {time.monotonic() - t0:.0f} s)\n", flush=True)
    if len(runs) > 1:
        print(f"benchmarks: {len(runs)} in {(time.monotonic() - start) / 60:.1f} min")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
