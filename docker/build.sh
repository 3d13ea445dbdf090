#!/usr/bin/env bash
# Build the wpt image on a machine whose builds cannot reach a registry or PyPI:
#  1. wheels for the image's Python (3.11, x86-64 Linux) are put in docker/wheels/: the
#     project's own (pure Python, reproducible: SOURCE_DATE_EPOCH is the last commit's time)
#     and its dependencies, fetched as binary wheels for that Python whatever the host's is;
#  2. without BASE in the local image store, a Debian bookworm base (python3, venv) is
#     bootstrapped with debootstrap, its apt caches and lists removed, and imported; the
#     runtime's base (RUNTIME_BASE) is the same tree without venv and the pip and setuptools
#     wheels it carries;
#  3. docker build --network host installs the wheels offline (--no-index); images a build
#     leaves untagged are removed afterwards.
# The image is tagged wpt:REV, REV the checkout's revision (and a hash of its uncommitted
# changes, if any), so two builds on one daemon never take each other's tag; wpt:latest then
# names the newest build. The tag is the last line printed (TAG=FILE writes it there too).
# A wheel whose bytes did not change is not rewritten, so a rebuild with nothing changed
# reuses every layer. Online users can simply: docker build -f docker/Dockerfile -t wpt .
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
BASE=${BASE:-wpt-base:bookworm-3}
RUNTIME_BASE=${RUNTIME_BASE:-$BASE-runtime}
IMAGE_PY=3.11  # the base's python3 (Debian bookworm); the wheels must be built for it
WHEELS=docker/wheels

if ! "$PY" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; then
    echo "docker/build.sh: needs Python >= 3.11 on the host to read pyproject.toml" \
         "(PYTHON=$PY is older or missing)" >&2
    exit 2
fi
need() {  # a tool the build needs, and the package that has it
    if ! command -v "$1" >/dev/null 2>&1; then
        echo "docker/build.sh: needs $1, which is not installed (Debian/Ubuntu:" \
             "sudo apt-get install $2; docs/containers.md)" >&2
        exit 2
    fi
}
need docker docker.io
host_py=$("$PY" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
new=$(mktemp -d)
trap 'rm -rf "$new"' EXIT
export SOURCE_DATE_EPOCH=${SOURCE_DATE_EPOCH:-$(git log -1 --format=%ct 2>/dev/null || echo 315532800)}
if [ "$host_py" = "$IMAGE_PY" ]; then
    "$PY" -m pip wheel --quiet --wheel-dir "$new" .
else
    # another host Python: the project's wheel is pure Python; the dependencies are fetched
    # as binary wheels for the image's interpreter and platform
    echo "docker/build.sh: host Python $host_py; fetching wheels for the image's Python $IMAGE_PY"
    "$PY" -m pip wheel --quiet --no-deps --wheel-dir "$new" .
    deps=$("$PY" -c 'import tomllib; print("\n".join(tomllib.load(open("pyproject.toml", "rb"))["project"]["dependencies"]))')
    if ! "$PY" -m pip download --quiet --dest "$new" --only-binary=:all: \
            --python-version "$IMAGE_PY" --implementation cp --abi "cp${IMAGE_PY/./}" \
            --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 \
            --platform manylinux2014_x86_64 --platform any $deps; then
        echo "docker/build.sh: could not fetch binary wheels for Python $IMAGE_PY;" \
             "run it with a Python $IMAGE_PY: make docker PYTHON=python$IMAGE_PY" >&2
        exit 2
    fi
fi
# refresh docker/wheels/ only where a wheel's bytes changed (the COPY layer is then reused)
mkdir -p "$WHEELS"
for f in "$WHEELS"/*.whl; do
    [ -e "$f" ] && [ ! -e "$new/$(basename "$f")" ] && rm -f "$f"
done
for f in "$new"/*.whl; do
    cmp -s "$f" "$WHEELS/$(basename "$f")" || cp "$f" "$WHEELS/"
done

if ! docker image inspect "$BASE" >/dev/null 2>&1 || ! docker image inspect "$RUNTIME_BASE" >/dev/null 2>&1; then
    need debootstrap debootstrap  # the base image is bootstrapped: no registry is needed
    root=$(mktemp -d)
    debootstrap --variant=minbase --include=python3,python3-venv bookworm "$root"
    rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
    tar -C "$root" -c . | docker import - "$BASE"
    # the runtime's base: no venv module, no pip or setuptools wheels (nothing installs there)
    chroot "$root" dpkg --purge python3-venv python3.11-venv python3-pip-whl \
        python3-setuptools-whl >/dev/null
    rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
    tar -C "$root" -c . | docker import - "$RUNTIME_BASE"
    rm -rf "$root"
fi

# the revision: the commit, and a hash of what is not committed (diff and untracked files)
if rev=$(git rev-parse --short=12 HEAD 2>/dev/null); then
    if [ -n "$(git status --porcelain --untracked-files=normal 2>/dev/null)" ]; then
        dirt=$({ git diff HEAD; git ls-files --others --exclude-standard -z | xargs -0 -r cat; } \
               | sha256sum | cut -c1-8)
        rev="$rev-dirty-$dirt"
    fi
else  # no git: the wheels' contents name the build
    rev=nogit-$(cat "$WHEELS"/*.whl | sha256sum | cut -c1-12)
fi
version=$("$PY" -c 'import tomllib; print(tomllib.load(open("pyproject.toml", "rb"))["project"]["version"])')
source=$(git config --get remote.origin.url 2>/dev/null || true)
created=$(date -u -d "@$SOURCE_DATE_EPOCH" +%Y-%m-%dT%H:%M:%SZ)
args=(--network host --build-arg BASE="$BASE" --build-arg RUNTIME_BASE="$RUNTIME_BASE"
      --build-arg VERSION="$version" --build-arg REVISION="$rev" --build-arg SOURCE="$source"
      --build-arg CREATED="$created" -f docker/Dockerfile)
# The install stage is tagged (wpt-install:REV): the classic builder's layer cache is that
# image, so keeping it is what lets a rebuild with nothing changed reuse every layer
# (`docker image rm $(docker images -q wpt-install)` frees it). What a build leaves untagged
# is removed.
docker build "${args[@]}" --target install -t "wpt-install:$rev" .
docker build "${args[@]}" -t "wpt:$rev" .
docker tag "wpt:$rev" wpt:latest
docker image prune --force --filter label=org.wpt.stage >/dev/null
[ -z "${TAG:-}" ] || echo "wpt:$rev" > "$TAG"
echo "wpt:$rev"
