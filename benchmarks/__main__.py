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
}


def main(argv: list[str]) -> int:
    if argv and argv[0] in ("-h", "--help"):
        print(f"python -m benchmarks [NAME ...]: run these benchmarks (default: all of them), "
              f"each printing its table and how long it took. "
              f"NAME: {', '.join(SUITES)}")  # fmt: skip
        return 0
    names = argv or list(SUITES)
    unknown = [n for n in names if n not in SUITES]
    if unknown:
        print(f"unknown benchmark '{unknown[0]}' (known: {', '.join(SUITES)})", file=sys.stderr)
        return 2
    if not argv:
        listed = ", ".join(names)
        print(f"benchmarks: all {len(names)} ({listed}); each says how long it took "
              "(python -m benchmarks NAME runs one)\n")  # fmt: skip
    start = time.monotonic()
    for name in names:
        t0 = time.monotonic()
        SUITES[name]()
        print(f"({name}: {time.monotonic() - t0:.0f} s)\n", flush=True)
    if len(names) > 1:
        print(f"benchmarks: {len(names)} in {(time.monotonic() - start) / 60:.1f} min")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
