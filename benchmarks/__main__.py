"""Run the benchmarks and print their tables: `python -m benchmarks [NAME ...]`."""

from __future__ import annotations

import sys

from benchmarks import (
    bench_controller,
    bench_fleet,
    bench_helms,
    bench_plant,
    bench_run,
    bench_startup,
    bench_sweep,
    bench_upload,
    bench_zenoh,
    study_adaptation,
    study_autopilots,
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
    "zenoh": bench_zenoh.main,
    "mismatch": study_mismatch.main,
    "autopilots": study_autopilots.main,
    "adaptation": study_adaptation.main,
    "corner": study_corner.main,
    "turns": study_turns.main,
    "matrix": study_matrix.main,
    "sweep": bench_sweep.main,
    "fleet": bench_fleet.main,
}


def main(argv: list[str]) -> int:
    names = argv or list(SUITES)
    for name in names:
        if name not in SUITES:
            print(f"unknown benchmark '{name}' (known: {', '.join(SUITES)})", file=sys.stderr)
            return 2
        SUITES[name]()
        print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
