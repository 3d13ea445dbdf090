"""`wpt sweep`'s scenario specification (TOML; docs/sweep.md): read strictly, then sampled on
a grid or at random (seeded) into scenarios, each a JSON-able dict that names one flight.

Every key of [scenario] (and its sub-tables) takes a value (fixed), a list of values (a grid
axis; at random, one drawn with equal chances) or a table {min, max} (at random, uniform, per
component for a vector; on a grid `steps` evenly spaced values from min to max).

Two keys are arms, not draws: `controller` (core/helms.py: paper, px4, ardupilot, pid) and
`vehicle` (bundled names or vehicle files). Every draw is flown by every arm (their product)
with the same seed and the same parameters, so that the arms' results are paired: scenario
id = draw x arms + arm, and the arms of one draw share its seed.
"""

from __future__ import annotations

import hashlib
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wpt_service.core.input_file import path_problem, read_toml
from wpt_service.core.sensors import NavigationErrors
from wpt_service.core.vehicle_file import SCALE_GROUPS


class SpecError(ValueError):
    """A specification that cannot be used: file, key and what is wrong (exit 2)."""


#: [scenario] keys -> (components, 0 for a scalar; unit; lowest value allowed or None;
#: largest magnitude allowed). The magnitudes bound what a scenario can mean, not what it
#: can survive: a w of 1 MN, a 10 m/s current or 100 m of position noise still fly (and
#: fail, as a record); beyond them a value is a typo.
SCENARIO_KEYS: dict[str, tuple[int, str, float | None, float]] = {
    "mission": (-1, "path", None, 0.0),  # a .plan or WPL file, relative to the spec
    "disturbance_n": (6, "N, N m (inertial, constant part)", None, 1e6),
    "current_mps": (3, "m/s NED (constant part)", None, 10.0),
    "seabed_m": (0, "m, the seabed's depth (none unless given; core/sea.py)", 0.0, 11e3),
    "start_offset_m": (3, "m NED from the plan's home (down >= 0)", None, 10e3),
    "start_heading_deg": (0, "deg from north", None, 360.0),
    "start_speed_mps": (0, "m/s, surge", 0.0, 10.0),
    **{f"plant_scale.{g}": (0, "factor", 0.0, 10.0) for g in SCALE_GROUPS},
    **{
        f"navigation.{k}": (3, "m/s", None, 10.0)
        if k == "velocity_bias_mps"
        else (0, k.split("_", 2)[-1], 0.0, 10.0 if k.startswith("latency") else 100.0)
        for k in NavigationErrors.__dataclass_fields__
    },
    "current_variation.sigma_mps": (3, "m/s", 0.0, 10.0),
    "current_variation.tau_s": (0, "s", 0.0, 1e6),
    "current_variation.bound_mps": (3, "m/s", 0.0, 10.0),
    "disturbance_variation.sigma_n": (6, "N, N m", 0.0, 1e6),
    "disturbance_variation.tau_s": (0, "s", 0.0, 1e6),
    "disturbance_variation.bound_n": (6, "N, N m", 0.0, 1e6),
}
#: [scenario] keys that are arms (module docstring): name -> what a value is
ARM_KEYS = {
    "controller": "a helm (core/helms.py: paper, px4, ardupilot, pid)",
    "vehicle": "a bundled vehicle's name or a vehicle file (relative to the spec)",
}
#: [sweep] duration_s and rate_hz: the bounds of wpt simulate's --duration and --rate
MAX_DURATION_S = 1e6
RATE_RANGE_HZ = (1.0, 1000.0)
#: a grid axis's steps, and a sweep's scenarios, at most
MAX_SCENARIOS = 1_000_000
SWEEP_KEYS = {
    "sampling": "random|grid",
    "scenarios": "count (random)",
    "seed": "integer",
    "vehicle": "name or file",
    "duration_s": "s",
    "rate_hz": "Hz",
}
DEFAULTS = {"sampling": "random", "seed": 0, "vehicle": "nps-auv2", "duration_s": 900.0,
            "rate_hz": 50.0}  # fmt: skip


@dataclass(frozen=True)
class Axis:
    """One [scenario] key: its choices (fixed: one) or its range."""

    key: str
    choices: tuple[Any, ...] = ()
    low: Any = None
    high: Any = None
    steps: int = 0

    def grid(self) -> list[Any]:
        if self.choices:
            return list(self.choices)
        lo, hi = np.asarray(self.low, float), np.asarray(self.high, float)
        return [_plain(lo + (hi - lo) * f) for f in np.linspace(0.0, 1.0, self.steps)]

    def draw(self, rng: np.random.Generator) -> Any:
        if self.choices:
            return self.choices[int(rng.integers(len(self.choices)))]
        lo, hi = np.asarray(self.low, float), np.asarray(self.high, float)
        return _plain(lo + (hi - lo) * rng.random(lo.shape))

    @property
    def count(self) -> int:
        """The values on a grid (without making them)."""
        return len(self.choices) if self.choices else self.steps

    @property
    def varies(self) -> bool:
        return len(self.choices) != 1


def _plain(v: np.ndarray) -> Any:
    return float(v) if v.ndim == 0 else [float(x) for x in v]


@dataclass(frozen=True)
class Spec:
    path: Path
    sampling: str
    scenarios: int
    seed: int
    vehicle: str
    duration_s: float
    rate_hz: float
    axes: tuple[Axis, ...] = field(default_factory=tuple)
    digest: str = ""
    #: the arms (ARM_KEYS given in [scenario]): key -> its values, in the spec's order
    arms: tuple[tuple[str, tuple[str, ...]], ...] = ()

    def arm_combinations(self) -> list[dict[str, str]]:
        """Each arm's values by key (one empty arm when the spec names none)."""
        keys = [k for k, _ in self.arms]
        return [dict(zip(keys, c)) for c in itertools.product(*(v for _, v in self.arms))]

    def sample(self) -> list[dict[str, Any]]:
        """The scenarios (id, seed of its flight, params by key), in id order: each draw of
        the axes flown by every arm, with the draw's seed (module docstring)."""
        if self.sampling == "grid":
            combos = itertools.product(*(a.grid() for a in self.axes))
            params = [dict(zip([a.key for a in self.axes], c)) for c in combos]
        else:
            rng = np.random.default_rng(self.seed)
            params = [{a.key: a.draw(rng) for a in self.axes} for _ in range(self.scenarios)]
        flight_seeds = np.random.SeedSequence(self.seed).generate_state(len(params), np.uint64)
        arms = self.arm_combinations()
        return [
            {
                "id": i * len(arms) + a,
                "seed": int(flight_seeds[i]) >> 1,
                "params": {**p, **arm},
                "spec": self.digest,
            }
            for i, p in enumerate(params)
            for a, arm in enumerate(arms)
        ]

    @property
    def vehicles(self) -> tuple[str, ...]:
        """The vehicles the scenarios fly: the arms' or [sweep] vehicle."""
        given = dict(self.arms).get("vehicle")
        if given is None:
            return (self.vehicle,)
        return tuple(vehicle_path(v, self.path.parent) for v in given)

    @property
    def missions(self) -> tuple[str, ...]:
        """The mission files the scenarios fly (relative to the specification)."""
        return next(a.choices for a in self.axes if a.key == "mission")

    @property
    def common(self) -> dict[str, Any]:
        """What every scenario shares (the [sweep] table)."""
        return {"vehicle": self.vehicle, "duration_s": self.duration_s, "rate_hz": self.rate_hz,
                "base": str(self.path.parent)}  # fmt: skip


def read_spec(path: Path) -> Spec:
    """Read and check a specification (SpecError: file, key, what is wrong)."""
    raw, doc = _load(path)
    s = _sweep_settings(doc, path)
    flat = _flatten(_table(doc.get("scenario", {}), path, "[scenario]"), path)
    arms = tuple((k, _arm(k, flat.pop(k), path)) for k in ARM_KEYS if k in flat)
    if "mission" not in flat:
        raise SpecError(f"{path}: [scenario] mission: required (a .plan or WPL file, or a list)")
    axes = tuple(_axis(k, flat[k], path, s["sampling"]) for k in sorted(flat))
    for m in next(a for a in axes if a.key == "mission").choices:
        problem = path_problem(path.parent / m)
        if problem is not None:
            raise SpecError(f"{path}: [scenario] mission: {m}: {problem} (relative to the spec)")
    digest = hashlib.sha256(raw).hexdigest()[:16]
    vehicle = s["vehicle"]
    if vehicle.endswith(".toml") and not Path(vehicle).is_absolute():
        vehicle = str(path.parent.resolve() / vehicle)  # a file: relative to the spec, as missions
    spec = Spec(path, s["sampling"], int(s.get("scenarios", 0)), s["seed"], vehicle,
                float(s["duration_s"]), float(s["rate_hz"]), axes, digest, arms)  # fmt: skip
    count = math.prod(a.count for a in axes) if spec.sampling == "grid" else spec.scenarios
    count *= math.prod(len(v) for _, v in arms)
    if count > MAX_SCENARIOS:
        raise SpecError(f"{path}: {count} scenarios: at most {MAX_SCENARIOS:,} per sweep")
    return spec


def _load(path: Path) -> tuple[bytes, dict[str, Any]]:
    raw, doc = read_toml(path, "a sweep specification (TOML)", error=SpecError)
    unknown = set(doc) - {"sweep", "scenario"}
    if unknown:
        raise SpecError(
            f"{path}: unknown table [{sorted(unknown)[0]}] (tables: [sweep], [scenario])"
        )
    return raw, doc


def _whole(v: Any, lo: int) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= lo


def _sweep_settings(doc: dict[str, Any], path: Path) -> dict[str, Any]:
    """[sweep] with its defaults, checked."""
    sweep = _table(doc.get("sweep", {}), path, "[sweep]")
    for key in sweep:
        if key not in SWEEP_KEYS:
            raise SpecError(f"{path}: [sweep] {key}: unknown key (keys: {', '.join(SWEEP_KEYS)})")
    s = {**DEFAULTS, **sweep}
    problems = {
        "sampling": None if s["sampling"] in ("random", "grid") else
        f"must be 'random' or 'grid', not {s['sampling']!r}",
        "duration_s": None if _number(s["duration_s"]) and 0 < s["duration_s"] <= MAX_DURATION_S
        else f"must be a positive number of seconds, at most {MAX_DURATION_S:g}",
        "rate_hz": None if _number(s["rate_hz"]) and RATE_RANGE_HZ[0] <= s["rate_hz"] <=
        RATE_RANGE_HZ[1] else "must be in [{:g}, {:g}] Hz (as --rate)".format(*RATE_RANGE_HZ),
        "seed": None if _whole(s["seed"], 0) else "must be a whole number >= 0",
        "vehicle": None if isinstance(s["vehicle"], str) else
        "must be a name or a file (a string)",
        "scenarios": None if (s["sampling"] == "random") == _whole(s.get("scenarios"), 1) else
        "random sampling needs a count >= 1; a grid's count is its axes' product (remove it)",
    }  # fmt: skip
    for key, problem in problems.items():
        if problem is not None:
            raise SpecError(f"{path}: [sweep] {key}: {problem}")
    return s


def _table(v: Any, path: Path, where: str) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise SpecError(f"{path}: {where}: must be a table")
    return v


def _flatten(t: dict[str, Any], path: Path) -> dict[str, Any]:
    """[scenario] with its sub-tables as dotted keys (a {min, max} table is a value)."""
    out: dict[str, Any] = {}
    for k, v in t.items():
        if isinstance(v, dict) and not ({"min", "max"} & set(v)):
            for k2, v2 in v.items():
                out[f"{k}.{k2}"] = v2
        else:
            out[k] = v
    for k in out:
        if k not in SCENARIO_KEYS and k not in ARM_KEYS:
            raise SpecError(f"{path}: [scenario] {k}: unknown key (docs/sweep.md lists them)")
    return out


def _arm(key: str, v: Any, path: Path) -> tuple[str, ...]:
    """An arm's values (ARM_KEYS): a string or a list of distinct strings (a vehicle file is
    kept as given, relative to the spec, as the missions are: `vehicle_path`)."""
    from wpt_service.core.helms import HELMS

    where = f"{path}: [scenario] {key}"
    values = v if isinstance(v, list) else [v]
    if not values or not all(isinstance(x, str) and x for x in values):
        raise SpecError(f"{where}: expected {ARM_KEYS[key]}, or a list of them; got {v!r}")
    if len(set(values)) != len(values):
        raise SpecError(f"{where}: {v!r} names one twice")
    if key == "controller":
        for x in values:
            if x not in HELMS:
                raise SpecError(f"{where}: unknown controller {x!r} (known: {', '.join(HELMS)})")
    return tuple(values)


def vehicle_path(name: str, base: str | Path) -> str:
    """A vehicle arm's value as load_vehicle takes it: a file relative to the spec's folder
    `base`, or a bundled vehicle's name."""
    if name.endswith(".toml") and not Path(name).is_absolute():
        return str(Path(base).resolve() / name)
    return name


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _value(key: str, v: Any, path: Path) -> Any:
    """One value of key, checked: a number, an n-vector or a path."""
    n, unit, lo, most = SCENARIO_KEYS[key]
    where = f"{path}: [scenario] {key}"
    if n < 0:
        if not isinstance(v, str):
            raise SpecError(f"{where}: expected a file name (a string), got {v!r}")
        return v
    if n == 0:
        if not _number(v):
            raise SpecError(f"{where}: expected a number ({unit}), got {v!r}")
        vals = [float(v)]
    else:
        if not (isinstance(v, list) and len(v) == n and all(_number(x) for x in v)):
            raise SpecError(f"{where}: expected {n} numbers ({unit}), got {v!r}")
        vals = [float(x) for x in v]
    if lo is not None and any(x < lo for x in vals):
        raise SpecError(f"{where}: must be >= {lo:g} ({unit}), got {v!r}")
    if any(abs(x) > most for x in vals):
        raise SpecError(f"{where}: out of range: at most {most:g} in magnitude ({unit}), got {v!r}")
    return vals[0] if n == 0 else vals


def _axis(key: str, v: Any, path: Path, sampling: str) -> Axis:
    n = SCENARIO_KEYS[key][0]
    where = f"{path}: [scenario] {key}"
    if isinstance(v, dict):
        extra = set(v) - {"min", "max", "steps"}
        if extra or not {"min", "max"} <= set(v):
            raise SpecError(
                f"{where}: a range is {{min, max}} (and steps on a grid), got {sorted(v)}"
            )
        if n < 0:
            raise SpecError(f"{where}: a file cannot be a range: give a list")
        low, high = _value(key, v["min"], path), _value(key, v["max"], path)
        if np.any(np.asarray(low) > np.asarray(high)):
            raise SpecError(f"{where}: min must not exceed max")
        steps = v.get("steps", 0)
        if sampling == "grid" and not (_whole(steps, 2) and steps <= MAX_SCENARIOS):
            got = "" if "steps" not in v else f", got {steps!r}"
            raise SpecError(
                f"{where}: a range on a grid needs steps, a whole number in "
                f"[2, {MAX_SCENARIOS}]{got}"
            )
        return Axis(key, (), low, high, int(steps))
    is_choice = isinstance(v, list) and (n <= 0 or (v and isinstance(v[0], list)))
    if is_choice:
        if not v:
            raise SpecError(f"{where}: an empty list")
        return Axis(key, tuple(_value(key, x, path) for x in v))
    return Axis(key, (_value(key, v, path),))
