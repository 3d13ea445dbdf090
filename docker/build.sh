#!/usr/bin/env bash
# Build the wpt image on a machine whose builds cannot reach a registry or PyPI:
#  1. the project's wheels and all its dependencies are built on the host (pip wheel);
#  2. without BASE in the local image store, a Debian bookworm base (python3, venv) is
#     bootstrapped with debootstrap and imported as wpt-base:bookworm;
#  3. docker build --network host installs the wheels offline (--no-index).
# Online users can simply: docker build -f docker/Dockerfile -t wpt .
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
BASE=${BASE:-wpt-base:bookworm}
rm -f docker/wheels/*.whl
"$PY" -m pip wheel --quiet --wheel-dir docker/wheels .
if ! docker image inspect "$BASE" >/dev/null 2>&1; then
    root=$(mktemp -d)
    debootstrap --variant=minbase --include=python3,python3-venv bookworm "$root"
    tar -C "$root" -c . | docker import - "$BASE"
    rm -rf "$root"
fi
docker build --network host --build-arg BASE="$BASE" -f docker/Dockerfile -t wpt:latest .
