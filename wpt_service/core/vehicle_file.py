"""The vehicle file format: every key, its unit, shape, default and sign, and the reader that
checks a parsed TOML file against them (docs/vehicle-files.md explains the format).

VEHICLE_KEYS is the one table of a vehicle's parameters. Each key is read from the file as
`[section] name`, is `Vehicle.section.name` in Python and `section_name` (`Key.param`) in the
compiled kernels' parameters (model.VehicleParams), in SI units there (`Key.si`: degrees become
radians). Adding a parameter is one key here, plus its value in the data files.

A vehicle file holds one number per key as an inline table ``{ value, unit, source }``. The
reader checks presence, unknown keys (a misspelt key is an error, not a silent default), the
unit, the shape and the sign of each value, and returns the values with the keys that took
their default. The physics checks that need matrices (assumption (3), dissipative damping)
are `wpt_service.core.model.vehicle_from_dict`'s. No numpy here: the command line lists the
format without loading the math.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from wpt_service.core.model_names import VehicleFileError

Value = float | tuple[float, ...] | bool

#: the units of the six-vector damping terms (forces, then moments)
_LINEAR = "N s/m (1-3), N m s/rad (4-6)"
_QUADRATIC = "kg/m (1-3), kg m^2 (4-6)"


#: The largest magnitude of any value in SI units: 1e9 is the mass in kg of a
#: million-tonne ship; our vehicles' largest is 5.34e4 (the NPS AUV II's weight in N).
#: Beyond it the model's products overflow (kt0 = 1e308 gave an infinite thrust).
MAX_MAGNITUDE = 1e9


@dataclass(frozen=True)
class Key:
    """One key of the format.

    shape: 0 a number, 3 or 6 a list of that many numbers, -1 a boolean.
    default: None when the key is required.
    sign: "" any, ">0", ">=0", "<=0", "<0", "0..1" (0 <= x < 1), "angle" (0 < x <= 90 deg).
    group: the --plant-scale group the key belongs to ("" none).
    """

    section: str
    name: str
    unit: str
    shape: int
    default: Value | None
    sign: str
    group: str
    meaning: str

    @property
    def path(self) -> str:
        return f"[{self.section}] {self.name}"

    @property
    def param(self) -> str:
        """The key's name among the kernels' parameters (model.VehicleParams)."""
        return f"{self.section}_{self.name}"

    def si(self, value: Value) -> Value:
        """The file's value in SI units, as Vehicle and the kernels hold it (deg -> rad)."""
        if self.unit in ("deg", "deg/s"):
            if isinstance(value, tuple):
                return tuple(math.radians(v) for v in value)
            assert isinstance(value, float)
            return math.radians(value)
        return value


def _k(
    section: str,
    name: str,
    unit: str,
    meaning: str,
    *,
    shape: int = 0,
    default: Value | None = None,
    sign: str = "",
    group: str = "",
) -> Key:
    return Key(section, name, unit, shape, default, sign, group, meaning)


_ADDED_MASS_DIAG = (
    ("X_udot", "kg", "surge added mass derivative dX/du_dot"),
    ("Y_vdot", "kg", "sway added mass derivative dY/dv_dot"),
    ("Z_wdot", "kg", "heave added mass derivative dZ/dw_dot"),
    ("K_pdot", "kg m^2", "roll added inertia derivative dK/dp_dot"),
    ("M_qdot", "kg m^2", "pitch added inertia derivative dM/dq_dot"),
    ("N_rdot", "kg m^2", "yaw added inertia derivative dN/dr_dot"),
)
_ADDED_MASS_COUPLED = (
    ("Y_rdot", "kg m", "sway-yaw coupling dY/dr_dot = dN/dv_dot"),
    ("Z_qdot", "kg m", "heave-pitch coupling dZ/dq_dot = dM/dw_dot"),
    ("Y_pdot", "kg m", "sway-roll coupling dY/dp_dot = dK/dv_dot"),
    ("K_rdot", "kg m^2", "roll-yaw coupling dK/dr_dot = dN/dp_dot"),
)
_LIFT = (
    ("d_yv", "kg/m", "sway force per abs(u) v (hull lift)"),
    ("d_yr", "kg/rad", "sway force per abs(u) r"),
    ("d_nv", "kg", "yaw moment per abs(u) v"),
    ("d_nr", "kg m/rad", "yaw moment per abs(u) r"),
    ("d_zw", "kg/m", "heave force per abs(u) w (hull lift)"),
    ("d_zq", "kg/rad", "heave force per abs(u) q"),
    ("d_mw", "kg", "pitch moment per abs(u) w"),
    ("d_mq", "kg m/rad", "pitch moment per abs(u) q"),
    ("d_kp", "kg m/rad", "roll moment per abs(u) p"),
)

_LIFT_DIAGONAL = ("d_yv", "d_nr", "d_zw", "d_mq", "d_kp")


def _fin_keys(section: str, what: str) -> tuple[Key, ...]:
    return (
        _k(
            section,
            "force_coefficient",
            "N/((m/s)^2 rad)",
            f"{what} force per u^2 delta (any sign: the allocation inverts it)",
            sign="!=0",
            group=section,
        ),
        _k(
            section,
            "x",
            "m",
            f"{what} lever arm along body x from the origin (aft: < 0)",
            sign="<0",
        ),
        _k(section, "max_angle", "deg", "deflection limit, either side", sign="angle"),
        _k(section, "max_rate", "deg/s", "deflection rate limit", sign=">0"),
        _k(section, "time_constant", "s", "servo lag (first order)", sign=">0"),
    )


#: The default of a gain that is derived from the vehicle's model when its file gives none
#: (core/inner_loop_design.py): not a number, so that no arithmetic mistakes it for a value.
DERIVED = math.nan

#: The inner loops `wpt-sim --autopilot px4|ardupilot` closes for a guidance-level setpoint
#: (core/inner_loops.py): not the model's, not the controller's, and every one optional. The
#: six gains default to DERIVED: core/inner_loop_design.py derives them from the model.
_INNER_LOOP_KEYS: tuple[Key, ...] = (
    _k(
        "inner_loops",
        "heading_p",
        "1/rad",
        "rudder, as a fraction of its travel, per rad of heading error",
        default=DERIVED,
        sign=">0",
    ),
    _k(
        "inner_loops",
        "heading_d",
        "s",
        "rudder fraction per rad/s of yaw rate (damping)",
        default=DERIVED,
        sign=">=0",
    ),
    _k(
        "inner_loops",
        "pitch_p",
        "1/rad",
        "dive planes, as a fraction of their travel, per rad of pitch error",
        default=DERIVED,
        sign=">0",
    ),
    _k(
        "inner_loops",
        "pitch_d",
        "s",
        "dive-plane fraction per rad/s of pitch rate (damping)",
        default=DERIVED,
        sign=">=0",
    ),
    _k(
        "inner_loops",
        "speed_p",
        "s/m",
        "propeller, as a fraction of max rpm, per m/s of speed error",
        default=DERIVED,
        sign=">=0",
    ),
    _k(
        "inner_loops",
        "speed_i",
        "1/m",
        "propeller fraction per m of integrated speed error",
        default=DERIVED,
        sign=">=0",
    ),
    _k(
        "inner_loops",
        "speed_band",
        "m/s",
        "the speed integral runs only this close to the target",
        default=0.2,
        sign=">0",
    ),
    _k(
        "inner_loops",
        "max_pitch",
        "deg",
        "a climb-rate target becomes a pitch within this (ArduSub)",
        default=30.0,
        sign="angle",
    ),
)

#: Every key of the format, in the order of docs/vehicle-files.md.
VEHICLE_KEYS: tuple[Key, ...] = (
    _k("environment", "rho", "kg/m^3", "water density", default=1025.0, sign=">0"),
    _k("environment", "g", "m/s^2", "gravity", default=9.81, sign=">0"),
    _k("hull", "length", "m", "overall length (bounds the fins' lever arms)", sign=">0"),
    _k("rigid_body", "mass", "kg", "dry mass m", sign=">0"),
    _k("rigid_body", "weight", "N", "weight W = m g", sign=">0"),
    _k("rigid_body", "buoyancy", "N", "buoyancy B", sign=">0", group="buoyancy"),
    _k("rigid_body", "r_g", "m", "centre of gravity in body axes", shape=3),
    _k("rigid_body", "r_b", "m", "centre of buoyancy in body axes", shape=3, default=(0.0,) * 3),
    _k(
        "rigid_body",
        "inertia",
        "kg m^2",
        "Ix, Iy, Iz about the body origin",
        shape=3,
        sign=">0",
        group="inertia",
    ),
    _k(
        "rigid_body",
        "products",
        "kg m^2",
        "Ixy, Ixz, Iyz (I_b = [[Ix, -Ixy, -Ixz], ...])",
        shape=3,
        default=(0.0,) * 3,
        group="inertia",
    ),
    *(_k("added_mass", n, u, m, sign="<=0", group="added_mass") for n, u, m in _ADDED_MASS_DIAG),
    *(
        _k("added_mass", n, u, m, default=0.0, group="added_mass")
        for n, u, m in _ADDED_MASS_COUPLED
    ),
    _k(
        "coriolis",
        "munk_moment",
        "1",
        "keep C_A's off-diagonal blocks (Munk moments)",
        shape=-1,
        default=True,
    ),
    _k("damping", "linear", _LINEAR, "D_lin diagonal", shape=6, sign=">=0", group="damping"),
    _k(
        "damping",
        "linear_low_speed",
        _LINEAR,
        "D_ls diagonal, faded out as exp(-k U)",
        shape=6,
        default=(0.0,) * 6,
        sign=">=0",
        group="damping",
    ),
    _k(
        "damping",
        "low_speed_decay",
        "s/m",
        "k of exp(-k U)",
        default=0.0,
        sign=">=0",
    ),
    _k(
        "damping",
        "quadratic",
        _QUADRATIC,
        "D_quad diagonal (acts on abs(nu_i) nu_i)",
        shape=6,
        sign=">=0",
        group="damping",
    ),
    *(
        _k(
            "damping",
            n,
            u,
            m,
            default=0.0,
            sign=">=0" if n in _LIFT_DIAGONAL else "",
            group="damping",
        )
        for n, u, m in _LIFT
    ),
    _k("propeller", "max_rpm", "rpm", "rpm limit (either direction)", sign=">0"),
    _k("propeller", "time_constant", "s", "rpm lag (first order)", sign=">0"),
    _k("propeller", "thrust_deduction", "1", "t of T = (1 - t)(...)", default=0.0, sign="0..1"),
    _k(
        "propeller",
        "kt0",
        "N/(rev/s)^2",
        "thrust per n abs(n) at zero advance (n in rev/s)",
        sign=">0",
        group="thrust",
    ),
    _k(
        "propeller",
        "kt1",
        "N s/(m rev/s)",
        "thrust per u abs(n) (advance loss)",
        default=0.0,
        group="thrust",
    ),
    _k("propeller", "kq0", "N m/(rev/s)^2", "roll torque on the hull per n abs(n)"),
    _k("propeller", "kq1", "N m s/(m rev/s)", "roll torque per u abs(n)", default=0.0),
    *_fin_keys("rudder", "rudder"),
    *_fin_keys("dive_planes", "dive planes"),
    *_INNER_LOOP_KEYS,
    _k(
        "limits",
        "max_depth",
        "m",
        "depth rating: missions with deeper way-points are refused",
        default=math.inf,
        sign=">0",
    ),
)

#: Sections that hold free text, not {value, unit, source} entries.
TEXT_SECTIONS = ("sources",)
TOP_LEVEL_TEXT = ("name", "description")
SECTIONS = tuple(dict.fromkeys(k.section for k in VEHICLE_KEYS))
SCALE_GROUPS = tuple(dict.fromkeys(k.group for k in VEHICLE_KEYS if k.group))

_SIGN_TEXT = {
    ">0": "positive",
    ">=0": "zero or positive",
    "<=0": "zero or negative (SNAME convention: the added mass is minus this derivative)",
    "<0": "negative",
    "!=0": "non-zero",
    "0..1": "in [0, 1)",
    "angle": "in (0, 90] deg",
}


def _sign_ok(x: float, sign: str) -> bool:
    checks = {
        "": True,
        ">0": x > 0,
        ">=0": x >= 0,
        "<=0": x <= 0,
        "<0": x < 0,
        "!=0": x != 0,
        "0..1": 0 <= x < 1,
        "angle": 0 < x <= 90,
    }
    return checks[sign]


def normalise_unit(unit: str) -> str:
    """Units compare after spelling is normalised: '*' and a middle dot mean a space,
    superscripts mean ^2 and ^3, runs of spaces are one."""
    u = (
        unit.replace("*", " ")
        .replace("\u00b7", " ")
        .replace("\u00b2", "^2")
        .replace("\u00b3", "^3")
    )
    return " ".join(u.split())


@dataclass(frozen=True)
class VehicleTable:
    """A vehicle file's values by (section, key), checked against VEHICLE_KEYS."""

    name: str
    description: str
    values: Mapping[tuple[str, str], Value]
    defaulted: tuple[str, ...]  # "[section] key" of the values that took their default
    #: the vehicle file's own name when `name` is that of a variant (a scaled plant,
    #: "remus100 (damping=1.2)"); None: `name` is the file's
    base: str | None = None

    @property
    def model(self) -> str:
        """Which vehicle this is: the vehicle file's `name`, also for its scaled variants
        (what wpt-sim says it is, wpt_service.wire.vehicle_model)."""
        return self.base if self.base is not None else self.name

    def __getitem__(self, key: tuple[str, str]) -> Value:
        return self.values[key]

    def number(self, section: str, name: str) -> float:
        v = self.values[(section, name)]
        assert isinstance(v, float)
        return v

    def vector(self, section: str, name: str) -> tuple[float, ...]:
        v = self.values[(section, name)]
        assert isinstance(v, tuple)
        return v


def _check_entry(key: Key, entry: object, at: str) -> dict[str, Any]:
    """The entry's form: {value, unit, source}, a source given, the key's unit."""
    if not isinstance(entry, dict) or not {"value", "unit", "source"} <= entry.keys():
        raise VehicleFileError(
            f'{at}: must be {{ value = ..., unit = "{key.unit}", source = ... }}'
        )
    extra = set(entry) - {"value", "unit", "source"}
    if extra:
        raise VehicleFileError(f"{at}: unknown field(s) {', '.join(sorted(extra))}")
    if not str(entry["source"]).strip():
        raise VehicleFileError(
            f"{at}: empty source (where the number comes from, or 'assumed: ...')"
        )
    if normalise_unit(str(entry["unit"])) != normalise_unit(key.unit):
        raise VehicleFileError(f"{at}: unit must be '{key.unit}', not '{entry['unit']}'")
    return entry


def _entry_value(key: Key, entry: object, where: str) -> Value:
    """One {value, unit, source} entry checked against its key: unit, shape, sign."""
    at = f"{where}: {key.path}"
    value = _check_entry(key, entry, at)["value"]
    if key.shape == -1:
        if not isinstance(value, bool):
            raise VehicleFileError(f"{at}: expected true or false, not {value!r}")
        return value
    items = value if isinstance(value, list) else [value]
    if (key.shape == 0) == isinstance(value, list) or (key.shape and len(items) != key.shape):
        want = "a number" if key.shape == 0 else f"a list of {key.shape} numbers"
        raise VehicleFileError(f"{at}: expected {want} ({key.unit}), not {value!r}")
    numbers: list[float] = []
    for x in items:
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise VehicleFileError(f"{at}: {x!r} is not a finite number ({key.unit})")
        if abs(x) > MAX_MAGNITUDE:
            raise VehicleFileError(
                f"{at}: {float(x):g} is out of range: a coefficient is at most {MAX_MAGNITUDE:g} "
                f"in magnitude ({key.unit})"
            )
        if not _sign_ok(float(x), key.sign):
            raise VehicleFileError(f"{at}: {x} must be {_SIGN_TEXT[key.sign]} ({key.meaning})")
        numbers.append(float(x))
    return numbers[0] if key.shape == 0 else tuple(numbers)


def read_vehicle_table(data: Mapping[str, Any], where: str) -> VehicleTable:
    """Check a parsed vehicle file key by key; VehicleFileError names the file and the key."""
    known = set(SECTIONS) | set(TEXT_SECTIONS) | set(TOP_LEVEL_TEXT)
    for name, section in data.items():
        if name not in known:
            raise VehicleFileError(
                f"{where}: unknown section or key '{name}' (sections: {', '.join(SECTIONS)})"
            )
        if name in SECTIONS and not isinstance(section, dict):
            raise VehicleFileError(f"{where}: '{name}' must be a section [{name}]")
    for section in SECTIONS:
        names = {k.name for k in VEHICLE_KEYS if k.section == section}
        for name in data.get(section, {}):
            if name not in names:
                known_keys = ", ".join(sorted(names))
                raise VehicleFileError(
                    f"{where}: unknown key '{name}' in [{section}] (known: {known_keys})"
                )
    values: dict[tuple[str, str], Value] = {}
    defaulted: list[str] = []
    for key in VEHICLE_KEYS:
        entry = data.get(key.section, {}).get(key.name)
        if entry is None:
            if key.default is None:
                raise VehicleFileError(f"{where}: missing {key.path} ({key.meaning}, {key.unit})")
            values[(key.section, key.name)] = key.default
            defaulted.append(key.path)
        else:
            values[(key.section, key.name)] = _entry_value(key, entry, where)
    return VehicleTable(
        name=str(data.get("name", where)),
        description=str(data.get("description", "")),
        values=values,
        defaulted=tuple(defaulted),
    )


def parse_scales(text: str) -> dict[str, float]:
    """'damping=1.2,added_mass=0.8' as {group: factor}; ValueError names what is wrong."""
    scales: dict[str, float] = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        group, sep, factor = part.partition("=")
        group = group.strip()
        if not sep or group not in SCALE_GROUPS:
            raise ValueError(
                f"'{part}': expected GROUP=FACTOR with GROUP one of {', '.join(SCALE_GROUPS)}"
            )
        try:
            x = float(factor)
        except ValueError:
            raise ValueError(f"'{part}': {factor.strip()!r} is not a number") from None
        if not (math.isfinite(x) and x > 0):
            raise ValueError(f"'{part}': the factor must be a positive number")
        scales[group] = x
    if not scales:
        raise ValueError("expected GROUP=FACTOR[,GROUP=FACTOR...]")
    return scales


def scaled_table(table: VehicleTable, scales: Mapping[str, float]) -> VehicleTable:
    """The table with every key of each group multiplied by its factor (model mismatch)."""
    values: dict[tuple[str, str], Value] = dict(table.values)
    for key in VEHICLE_KEYS:
        factor = scales.get(key.group) if key.group else None
        if factor is None:
            continue
        v = values[(key.section, key.name)]
        values[(key.section, key.name)] = (
            tuple(x * factor for x in v) if isinstance(v, tuple) else float(v) * factor
        )
    label = ",".join(f"{g}={f:g}" for g, f in scales.items())
    return VehicleTable(
        name=f"{table.name} ({label})",
        description=table.description,
        values=values,
        defaulted=table.defaulted,
        base=table.model,
    )
