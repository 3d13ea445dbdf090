"""Compile (or load from numba's disk cache) every kernel a process will run, before it talks.

The model, plant, guidance, control-law and allocation kernels are compiled by numba on their
first call (~11 s here for all of them in one process) and cached on disk (`NUMBA_CACHE_DIR`,
else `__pycache__` beside the modules). A process that compiled lazily would do so inside its
first control cycle or plant step, with its socket unread for seconds: a simulator that misses
a service's commands, a service that misses its first deadlines. So each process calls
`warm_up` before it binds or connects, and `make` (and the container build) fills the cache
once after installing (`wpt compile`).

On a cold cache the work is split over two processes (the machine's two cores): a helper
compiles the control law and the LOS angles into the cache while this process compiles the
autopilot kernel's other callees, the plant and the rest; then `_fly`, the autopilot's kernel,
compiles last and finds its largest callees in the cache (numba loads a callee from the cache
when it is compiled there, IR for linking included). `_fly` alone took ~10 of ~11 s when
every callee compiled inside it, one after the other.

Numba keys its cache on the CPU (name and features, `codegen.magic_tuple()`): a cache filled
on one CPU model is silently recompiled on another. `NUMBA_CPU_NAME=generic` makes the cache
portable across hosts of one architecture (the container image sets it; the per-step cost is
measured by `python -m benchmarks startup`).
"""

from __future__ import annotations

import contextlib
import gc
import hashlib
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

ROLES = ("service", "vehicle", "all")


@dataclass(frozen=True)
class WarmUp:
    seconds: float  # wall time of the warm-up
    compiled: int  # kernels compiled (cache misses, the helper's too); 0: all from the cache
    kernels: int  # compiled kernels known to the process
    cache_dir: str  # where numba keeps them ("" when JIT is disabled)


def _kernel_modules() -> list[ModuleType]:
    from wpt_service.core import (
        autopilot,
        controller,
        environment_models,
        estimator,
        guidance,
        kinematics,
        model,
        perturbed_loop,
        plant,
    )

    return [
        kinematics,
        model,
        plant,
        guidance,
        controller,
        autopilot,
        environment_models,
        estimator,
        perturbed_loop,
    ]


def kernels() -> list:
    """Every numba dispatcher of the package (empty under NUMBA_DISABLE_JIT=1)."""
    from numba.core.registry import CPUDispatcher

    found: dict[int, object] = {}
    for mod in _kernel_modules():
        for obj in vars(mod).values():
            if isinstance(obj, CPUDispatcher):
                found[id(obj)] = obj
    return list(found.values())


def cache_dir() -> str:
    """Where numba caches this package's kernels ("" when JIT is disabled)."""
    for k in kernels():
        try:
            return str(k._cache._cache_path)  # numba internals: a hint for messages only
        except AttributeError:
            break
    return os.environ.get("NUMBA_CACHE_DIR", "")


def cache_is_cold() -> bool:
    """True when some kernel has no cache index on disk yet (it will compile)."""
    for k in kernels():
        try:
            index = k._cache._cache_file._index_path  # numba internals; a hint only
        except AttributeError:
            return False
        if not os.path.exists(index):
            return True
    return False


#: In the kernels' cache directory: the digest of the core's sources its kernels came from
SOURCES_STAMP = "wpt-kernel-sources.sha256"


def sources_digest() -> str:
    """SHA-256 over every source file of the numeric core, in name order."""
    core = Path(_kernel_modules()[0].__file__ or "").parent
    h = hashlib.sha256()
    for path in sorted(core.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def forget_stale_kernels(directory: str, digest: str) -> int:
    """Delete this package's cached kernels in `directory` unless they were compiled from the
    sources with `digest`; returns how many files went. numba checks only a kernel's own
    source file, so a kernel cached in autopilot.py would otherwise keep an edited model.py's
    old code compiled into it. A cache it cannot write (a read-only image) is left alone."""
    if not directory or not os.path.isdir(directory):
        return 0
    stamp = Path(directory) / SOURCES_STAMP
    try:
        if stamp.exists() and stamp.read_text().strip() == digest:
            return 0
        prefixes = tuple(m.__name__.rsplit(".", 1)[-1] + "." for m in _kernel_modules())
        stale = [
            f
            for f in Path(directory).iterdir()
            if f.name.startswith(prefixes) and f.suffix in (".nbi", ".nbc")
        ]
        for f in stale:
            f.unlink()
        stamp.write_text(digest + "\n")
    except OSError:
        return 0
    return len(stale)


def compiled_count() -> int:
    """Kernels compiled in this process so far (numba's cache misses)."""
    return sum(sum(k.stats.cache_misses.values()) for k in kernels())


def _exercise_service() -> None:
    from wpt_service.core.autopilot import AutopilotState, autopilot_step
    from wpt_service.core.controller import default_config
    from wpt_service.core.guidance import Waypoint
    from wpt_service.core.kinematics import euler_from_quaternion
    from wpt_service.core.model import load_vehicle, state_problem
    from wpt_service.wire.geodesy import DEFAULT_ORIGIN, to_ned

    veh = load_vehicle("nps-auv2")
    wps = [Waypoint(10.0, 0.0, 2.0), Waypoint(20.0, 5.0, 4.0)]
    for loop in ("exact", "actuator"):
        cfg = default_config(veh, loop=loop)
        ap = AutopilotState()
        for k in range(2):
            res = autopilot_step(
                veh,
                cfg,
                ap,
                wps,
                (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                (1.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                0.02 * k,
                0.02,
            )
            ap = res.state
    state_problem((0.0,) * 6, (1.0, 0.0, 0.0, 0.0, 0.0, 0.0), 2.0)
    euler_from_quaternion((1.0, 0.0, 0.0, 0.0))
    to_ned(63.44, 10.40, -1.0, DEFAULT_ORIGIN)


def _exercise_law() -> None:
    """The control law's kernel (_control_law, with the model's N(eta, nu) it calls) and the
    LOS angles', at the argument types the autopilot's kernel passes: the part of `_fly` a
    second process compiles on a cold cache (_law_helper)."""
    from wpt_service.core.controller import ControllerState, control_law, default_config
    from wpt_service.core.guidance import LosAngles, los_angles
    from wpt_service.core.model import load_vehicle

    veh = load_vehicle("nps-auv2")
    eta, nu = (0.0,) * 6, (1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    los = LosAngles(10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    control_law(veh, default_config(veh), ControllerState(), eta, nu, los, 1.0, 0.0)
    los_angles((10.0, 0.0, 2.0), eta, nu, 0.0)


def _exercise_fly_callees() -> None:
    """The autopilot kernel's other callees (switching, allocation, anti-windup, the record),
    at the argument types `_fly` passes, compiled while the second process compiles the
    control law and the LOS angles; `_fly` then finds them all compiled (here or in the
    cache)."""
    import numpy as np

    from wpt_service.core import autopilot as ap
    from wpt_service.core.controller import LAW_SIZE, default_config, roll_per_thrust, unpack_law
    from wpt_service.core.guidance import LosAngles, Waypoint
    from wpt_service.core.model import _implausible, actuator_wrench, load_vehicle

    veh = load_vehicle("nps-auv2")
    cp = default_config(veh)._params
    los = LosAngles(10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    roll_per_thrust(veh, 100.0, 1.0)
    actuator_wrench(veh, 100.0, 0.0, 0.0, 1.0)
    row, state, x = np.zeros(ap.REC_SIZE), np.zeros(ap.STATE_SIZE), np.zeros(ap.X_SIZE)
    x[6] = 1.0
    wps = np.array((Waypoint(10.0, 0.0, 2.0, 2.0, 1.0)._floats,))
    ap._switch_period(row, state, x, wps, 0, 0.0)
    law = unpack_law(np.zeros(LAW_SIZE), 0.0, 0.0, 0.0)
    command = ap._allocate(veh.p, law.tau, 1.0, (0.0, 0.0, 0.0), 0.02, 0.5, 1.0)
    a, w = ap.ST_ALPHA234, ap.ST_W_HAT
    alpha234, w_hat = state[a : a + 3], state[w : w + 6]
    controller = ap._anti_windup(cp, law, command[3], 0.0, alpha234, w_hat, 0.02)
    ap._record_period(row, 0, los, law, controller, command)
    _implausible(x, 2.0)


def _law_helper() -> subprocess.Popen[str] | None:
    """A second process compiling the control law and the LOS angles (_exercise_law) into the
    cache, the longest parts of the autopilot's kernel, while this one compiles the rest (on
    the machine's second core); it prints how many kernels it compiled. None if it cannot be
    started (this process then compiles everything)."""
    code = (
        "from wpt_service.cmdline.warmup import _exercise_law, compiled_count\n"
        "_exercise_law()\n"
        "print(compiled_count())\n"
    )
    # this process's package first on the child's path, whatever its working directory
    root = str(Path(__file__).resolve().parents[2])
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)
    try:
        return subprocess.Popen(
            [sys.executable, "-c", code],
            env=dict(os.environ, PYTHONPATH=path),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
    except OSError:
        return None


def _helper_compiled(helper: subprocess.Popen[str]) -> int:
    """Wait for _law_helper's process; the kernels it compiled (0 if it failed: this process
    compiles what is missing, and the cache stays consistent either way)."""
    try:
        out, _ = helper.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        helper.kill()
        helper.communicate()
        return 0
    words = out.split()
    return int(words[-1]) if helper.returncode == 0 and words and words[-1].isdigit() else 0


def _exercise_vehicle() -> None:
    from wpt_service.core.kinematics import quaternion_from_euler, rotation
    from wpt_service.core.model import ActuatorCommand, load_vehicle
    from wpt_service.core.plant import Environment, PlantState, step
    from wpt_service.wire.geodesy import DEFAULT_ORIGIN, from_ned

    veh = load_vehicle("nps-auv2")
    state = PlantState(nu=(1.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    for env in (Environment(), Environment(current_ned=(0.1, 0.0, 0.0))):
        step(state, ActuatorCommand(rpm=100.0, rudder=0.1, dive=0.1), 0.02, veh, env)
    rotation(0.0, 0.0, 0.0) @ (1.0, 0.0, 0.0)
    quaternion_from_euler(0.0, 0.0, 0.0)
    from_ned(1.0, 1.0, 1.0, DEFAULT_ORIGIN)


def _exercise_offline() -> None:
    import numpy as np

    from wpt_service.core.closed_loop import FlightSpec
    from wpt_service.core.controller import default_config
    from wpt_service.core.environment_models import GaussMarkov, GaussMarkovSource
    from wpt_service.core.estimator import EST_SIZE, GAIN_SIZE, _estimate, initial_estimate
    from wpt_service.core.guidance import Waypoint
    from wpt_service.core.model import load_vehicle
    from wpt_service.core.perturbed_loop import Perturbations, run_perturbed
    from wpt_service.core.plant import PlantState
    from wpt_service.core.sensors import NavigationErrors

    GaussMarkovSource(GaussMarkov((1.0,), 1.0), 0.02, np.random.default_rng(0)).draw(2)
    x, y, z3, z6 = np.zeros(EST_SIZE), np.zeros(12), np.zeros(3), np.zeros(6)  # as the service
    y[6] = 1.0
    veh = load_vehicle("nps-auv2")
    _estimate(veh.p, np.ones(GAIN_SIZE), x, y, 0.02, 0.02, z3, z6, True, 0.02)
    initial_estimate(y, 0.0)
    # the perturbed flight's kernel (perturbed_loop._fly_block and its callees): 0.1 s of one
    perturb = Perturbations(NavigationErrors(heading_noise_deg=0.1, latency_s=0.02), seed=0)
    start = PlantState(nu=(1.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    spec = FlightSpec(veh, veh, default_config(veh), (Waypoint(50.0, 0.0, 2.0),), start,
                      duration=0.1)  # fmt: skip
    run_perturbed(spec, perturb)


#: s between the "still compiling" marks on a cold cache (10-30 s in all: a loaded machine
#: takes three times a quiet one's)
TICK_S = 10.0


@contextlib.contextmanager
def ticking(notify: Callable[[str], None] | None, every_s: float = TICK_S) -> Iterator[None]:
    """While the body runs, `notify` gets the elapsed time every `every_s` (" 10 s ..."):
    a long compilation is not silence."""
    if notify is None:
        yield
        return
    stop = threading.Event()
    t0 = time.perf_counter()

    def tick() -> None:
        while not stop.wait(every_s):
            notify(f"{time.perf_counter() - t0:.0f} s ... ")

    thread = threading.Thread(target=tick, name="warm-up-ticks", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


def _exercise(role: str, helper: subprocess.Popen[str] | None) -> int:
    """Every kernel of `role`, with the helper (a cold cache) compiling the control law
    meanwhile: its kernels go to the cache, where `_fly` then finds them; this process
    compiles the rest, `_fly` last. Returns the kernels the helper compiled."""
    if helper is not None:
        _exercise_fly_callees()
    if role in ("vehicle", "all"):
        _exercise_vehicle()
    if role == "all":  # wpt simulate and wpt sweep
        _exercise_offline()
    compiled_elsewhere = 0 if helper is None else _helper_compiled(helper)
    if role in ("service", "all"):
        _exercise_service()
    return compiled_elsewhere


def warm_up(role: str = "all", notify: Callable[[str], None] | None = None) -> WarmUp:
    """Run every kernel `role` needs once. On a cold cache, `notify` gets the start of a line
    before and its end (the time) after; on a warm one it is not called."""
    if role not in ROLES:
        raise ValueError(f"role must be one of {ROLES}")
    t0 = time.perf_counter()
    forget_stale_kernels(cache_dir(), sources_digest())
    cold = cache_is_cold()
    if cold and notify is not None:
        notify("compiling kernels, first run only (10-30 s) ... ")
    before = compiled_count()
    # a signal is held while a kernel compiles (compile_guard), so it can stop us between two:
    # the helper is then stopped too
    helper = _law_helper() if cold and role in ("service", "all") else None
    try:
        with ticking(notify if cold else None):
            compiled_elsewhere = _exercise(role, helper)
    except BaseException:
        if cold and notify is not None:  # the line ends before the error's (or the signal's)
            notify("stopped\n")
        raise
    finally:
        if helper is not None and helper.poll() is None:
            helper.kill()
            helper.communicate()
    compiled = compiled_count() - before + compiled_elsewhere
    seconds = time.perf_counter() - t0
    if cold and notify is not None:
        notify(f"done in {seconds:.1f} s\n")
    elif compiled and notify is not None:  # an index was there but did not fit (another CPU)
        notify(f"compiled {compiled} kernels in {seconds:.1f} s (not in the cache yet)\n")
    return WarmUp(seconds=seconds, compiled=compiled, kernels=len(kernels()), cache_dir=cache_dir())


def settle_heap() -> None:
    """Move everything loaded so far (modules, compiled kernels, pymavlink's message classes)
    into the collector's permanent generation (gc.freeze), so that a full collection scans
    only what the loop allocates since. For the long-running loops (wpt run, wpt-sim), after
    the warm-up: measured in a 12-vehicle fleet, full collections took ~55 ms in both
    processes (each a few missed control instants) before this."""
    gc.collect()
    gc.freeze()


def stderr_notifier(prog: str) -> Callable[[str], None]:
    """A `notify` for warm_up that writes `prog: ...` to stderr as one line."""
    import sys

    at_line_start = True

    def notify(text: str) -> None:
        nonlocal at_line_start
        sys.stderr.write(f"{prog}: {text}" if at_line_start else text)
        sys.stderr.flush()
        at_line_start = text.endswith("\n")

    return notify


__all__ = ["ROLES", "WarmUp", "cache_dir", "cache_is_cold", "kernels", "stderr_notifier", "warm_up"]
