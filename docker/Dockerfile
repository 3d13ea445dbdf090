# One image for every role (wpt-sim, wpt run, wpt router): the roles share all their code
# and dependencies, so one image is smaller in total and cannot drift between roles.
#
#   docker build -f docker/Dockerfile -t wpt .                       # online: wheels from PyPI
#   make docker                                                       # offline, see build.sh
#
# BASE installs (it needs python3-venv); RUNTIME_BASE runs, and should hold no pip or
# setuptools (docker/build.sh bootstraps one without them; python:3.11-slim has both).
ARG BASE=python:3.11-slim
ARG RUNTIME_BASE=${BASE}

# Stage 1 installs into a venv; only the venv reaches the image (not the wheels or sources).
FROM ${BASE} AS install
# a label, so that docker/build.sh can remove this stage's untagged image after the build
LABEL org.wpt.stage=install
# wheels built on the host (docker/build.sh); empty for an online build
COPY docker/wheels/ /tmp/wheels/
COPY pyproject.toml README.md /src/
COPY wpt_service /src/wpt_service
COPY sim_vehicle /src/sim_vehicle
RUN set -eux; \
    python3 -m venv /opt/wpt; \
    if ls /tmp/wheels/*.whl >/dev/null 2>&1; then \
        /opt/wpt/bin/pip install --no-cache-dir --no-index --find-links /tmp/wheels wpt; \
    else \
        /opt/wpt/bin/pip install --no-cache-dir /src; \
    fi
# Compile every kernel into the image: a new container must not spend ~15 s compiling before
# it can serve. NUMBA_CPU_NAME=generic keys the cache on x86-64 in general rather than on the
# build host's CPU model and features, so it stays valid on any x86-64 host (numba silently
# recompiles when the key differs); `python -m benchmarks startup` measures its per-step cost.
ENV NUMBA_CACHE_DIR=/opt/wpt-cache NUMBA_CPU_NAME=generic
# then pip and setuptools leave: nothing at run time needs them (setuptools 66 has a CVE)
RUN /opt/wpt/bin/wpt compile && \
    /opt/wpt/bin/python -m pip uninstall --yes --quiet setuptools pip

FROM ${RUNTIME_BASE}
LABEL org.wpt.stage=runtime
COPY --from=install /opt/wpt /opt/wpt
# numba uses a cache directory only if it can write to it: the default user owns it; any
# other uid (or --read-only) gets a copy in /tmp (wpt_service/cmdline/kernel_cache.py)
COPY --from=install --chown=10001:10001 /opt/wpt-cache /opt/wpt-cache
COPY missions /missions
# /logs is writable by any uid (a named volume starts as a copy of it, mode included)
RUN useradd --create-home --uid 10001 --gid 0 wpt && mkdir -p /logs && chmod 1777 /logs

USER 10001:0
ENV PATH=/opt/wpt/bin:$PATH \
    NUMBA_CACHE_DIR=/opt/wpt-cache \
    NUMBA_CPU_NAME=generic \
    PYTHONUNBUFFERED=1 \
    WPT_ALIVE_FILE=/tmp/wpt.alive
WORKDIR /home/wpt
VOLUME ["/logs"]
# Healthy while the process's loop touches $WPT_ALIVE_FILE (every second: the service's
# control cycles, the simulator's loop, the router): stale after 3 s, unhealthy at the second
# stale check, so at most 33 s after a loop stopped (within 3 periods). The shell alone, no
# Python; what it costs is Docker's exec (~80 ms of CPU in dockerd, containerd and runc per
# check): 0.5 % of a core at this interval, 1.5 % at 5 s (docs/containers.md).
HEALTHCHECK --start-period=30s --interval=15s --timeout=5s --retries=2 \
    CMD ["sh", "-c", "test $(( $(date +%s) - $(stat -c %Y \"$WPT_ALIVE_FILE\") )) -le 3"]
# OCI labels: what the image is and what it was built from (docker/build.sh passes them);
# last, so that a new revision rebuilds no layer but these
ARG VERSION=unknown
ARG REVISION=unknown
ARG SOURCE=""
ARG CREATED=""
LABEL org.opencontainers.image.title="wpt" \
      org.opencontainers.image.description="Adaptive way-point tracking (Borhaug & Pettersen) for underactuated vehicles: wpt, wpt-sim, wpt router" \
      org.opencontainers.image.version="${VERSION}" \
      org.opencontainers.image.revision="${REVISION}" \
      org.opencontainers.image.source="${SOURCE}" \
      org.opencontainers.image.created="${CREATED}" \
      org.opencontainers.image.licenses="MIT"
CMD ["wpt", "--help"]
