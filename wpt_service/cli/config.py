"""The service configuration (`--config FILE.toml` on `wpt simulate` and `wpt run`): gains,
guidance and failsafe settings from defaults, a file and flags, each value with its origin.

Precedence: a flag over the file over the default. `wpt config show` prints the result as TOML
(a valid configuration file to start from), each value commented with its unit and origin.
Parsing needs no numpy; `controller_config` builds the controller's configuration.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wpt_service.cmdline.args import BadInputError, number, vehicle_choice
from wpt_service.core.input_file import read_toml
from wpt_service.core.model_names import LOOP_RESOLUTIONS, TURN_RADIUS_AUTO

if TYPE_CHECKING:
    from wpt_service.core.controller import ControllerConfig
    from wpt_service.core.estimator import EstimatorConfig
    from wpt_service.core.model import Vehicle
    from wpt_service.service.settings import ServiceSettings

GAIN_RULES = ("scaled", "paper", "explicit")


@dataclass(frozen=True)
class Setting:
    """One configuration key. kind: "number" (> 0), "number0" (>= 0), "number0_auto" (>= 0, or
    the string "auto"), "choice", "bool",
    "list3", "list3_0" (each >= 0), "list6"; flag: the command-line flag that overrides it
    (dest in args); most: the largest value a number (each of a list's) may take, the same
    for the file and the flag; least: the smallest, where "> 0" is not enough."""

    section: str
    name: str
    unit: str
    default: Any
    kind: str
    meaning: str
    flag: str | None = None
    dest: str | None = None
    choices: tuple[str, ...] = ()
    most: float | None = None
    least: float | None = None

    @property
    def key(self) -> str:
        return f"{self.section}.{self.name}"


SETTINGS: tuple[Setting, ...] = (
    Setting(
        "controller",
        "gains",
        "",
        "scaled",
        "choice",
        "gain rule: scaled from M (k, lambda, gamma_ratio), the paper's K=35, C=50, "
        "Gamma=10, or explicit K, C, Gamma",
        "--gains",
        "gains",
        GAIN_RULES,
    ),
    Setting("controller", "k", "1/s", 0.2, "number", "scaled rule: z1 pole, K = k I", most=100.0),
    Setting(
        "controller",
        "lambda",
        "1/s",
        1.0,
        "number",
        "scaled rule: z2 pole, C = lambda M_ii",
        most=100.0,
    ),
    Setting(
        "controller",
        "gamma_ratio",
        "1/s^2",
        0.04,
        "number",
        "scaled: Gamma = ratio M_ii",
        most=100.0,
    ),
    Setting(
        "controller", "K", "1/s", None, "list3", "explicit rule: diagonal of K in (32)", most=100.0
    ),
    Setting(
        "controller",
        "C",
        "N s/m (1-3), N m s/rad (4-6)",
        None,
        "list6",
        "explicit rule: diagonal of C in (36)-(39)",
        most=1e9,
    ),
    Setting(
        "controller",
        "Gamma",
        "per channel",
        None,
        "list6",
        "explicit rule: diagonal of Gamma in (41)",
        most=1e9,
    ),
    Setting(
        "controller",
        "loop",
        "",
        "exact",
        "choice",
        "algebraic-loop resolution",
        "--loop",
        "loop",
        LOOP_RESOLUTIONS,
    ),
    Setting(
        "controller",
        "adapt",
        "",
        True,
        "bool",
        "run the adaptive law (41)",
        "--no-adapt",
        "no_adapt",
    ),
    Setting(
        "controller", "theta_max_deg", "deg", 30.0, "number", "LOS pitch limit theta_max", most=89.0
    ),
    Setting(
        "controller",
        "u_guard_mps",
        "m/s",
        0.5,
        "number",
        "low-speed guard: the fin allocation divides by max(u, u_guard)^2",
        most=10.0,
    ),
    Setting(
        "controller",
        "command_filter_s",
        "s",
        0.0,
        "number0",
        "time constant T_f of the fin commands' first-order filter before their rate limit "
        "(docs/equations.md 4.10); 0: none",
        most=10.0,
    ),
    Setting(
        "estimator",
        "enabled",
        "",
        True,
        "bool",
        "the controller flies on the state estimate (wpt simulate, wpt sweep: when the "
        "navigation has noise or latency; wpt run: when this section gives the navigation's "
        "figures); false: on the navigation itself",
        "--no-estimator",
        "no_estimator",
    ),
    *(
        Setting(
            "estimator", name, unit, None, kind, f"{meaning} (unset: the navigation's)", most=most
        )
        for name, unit, kind, meaning, most in (
            ("position_noise_m", "m", "number0", "north/east white noise, 1 sigma", 100.0),
            ("depth_noise_m", "m", "number0", "depth white noise", 100.0),
            ("attitude_noise_deg", "deg", "number0", "roll and pitch white noise", 90.0),
            ("heading_noise_deg", "deg", "number0", "heading white noise", 180.0),
            ("rate_noise_deg_s", "deg/s", "number0", "body rates' white noise", 360.0),
            ("velocity_noise_mps", "m/s", "number0", "body velocities' white noise (DVL)", 10.0),
        )
    ),
    Setting(
        "estimator",
        "velocity_bias_mps",
        "m/s",
        None,
        "list3_0",
        "bound of the DVL's bias per body axis (u, v, w), in the positions' process noise "
        "(unset: 0.01 each when the navigation is noisy)",
        most=10.0,
    ),
    Setting(
        "estimator",
        "accel_noise_mps2",
        "m/s^2",
        0.05,
        "number",
        "the model's acceleration error in surge, sway and heave (process noise)",
        most=100.0,
    ),
    Setting(
        "estimator",
        "angular_accel_noise_deg_s2",
        "deg/s^2",
        0.5,
        "number",
        "the model's angular acceleration error (process noise)",
        most=3600.0,
    ),
    Setting(
        "estimator",
        "compensate_latency",
        "",
        True,
        "bool",
        "carry each measurement forward over its age (its time against the estimate's)",
    ),
    Setting(
        "guidance",
        "acceptance_radius_m",
        "m",
        4.0,
        "number",
        "sphere of acceptance of a way-point whose item gives none (param2 = 0)",
        most=10000.0,
    ),
    Setting(
        "guidance",
        "turn_radius_m",
        "m",
        0.0,
        "number0_auto",
        "turn anticipation: each corner's sphere widened to R tan(dchi/2), where a turn of "
        "this radius onto the next leg begins, and a way-point passed abeam reached (wpt "
        "vehicle check gives the vehicle's turning circle); \"auto\": the vehicle's own "
        "full-rudder turning radius; 0: the paper's switching, on the sphere alone",
        most=10000.0,
    ),
    Setting(
        "guidance",
        "end_of_mission",
        "",
        "stop",
        "choice",
        "after the last way-point: stop (thrust zero, fins neutral, HOLD) or surface first "
        "(a way-point at the surface ahead of the last one, then stop)",
        choices=("stop", "surface"),
    ),
    Setting(
        "sea",
        "seabed_m",
        "m",
        None,
        "number",
        "wpt simulate: the seabed's depth; the flight ends, by name, when the hull touches it "
        "(docs/equations.md 4.12; unset: no seabed)",
        "--seabed",
        "seabed",
        most=11000.0,
    ),
    Setting(
        "service",
        "rate_hz",
        "Hz",
        50.0,
        "number",
        "control rate",
        "--rate",
        "rate",
        most=1000.0,
        least=1.0,
    ),
    Setting(
        "service",
        "stale_telemetry_s",
        "s",
        0.25,
        "number",
        "wpt run: no ODOMETRY this long: no control, neutral setpoint",
        most=3600.0,
    ),
    Setting(
        "service",
        "link_timeout_s",
        "s",
        10.0,
        "number",
        "wpt run: the vehicle silent this long ends the run",
        "--link-timeout",
        "link_timeout",
        most=3600.0,
    ),
    Setting(
        "service",
        "status_every_s",
        "s",
        3600.0,
        "number0",
        "wpt run: a status line (way-point, cycles, overruns, the latency's p99 since the "
        "last) every this long of vehicle time; 0: none",
        "--status-every",
        "status_every",
        most=1e7,
    ),
    Setting(
        "service",
        "setup_timeout_s",
        "s",
        60.0,
        "number",
        "wpt run: each setup step is retried this long",
        "--setup-timeout",
        "setup_timeout",
        most=3600.0,
    ),
)
_BY_KEY = {s.key: s for s in SETTINGS}
SECTIONS = tuple(dict.fromkeys(s.section for s in SETTINGS))


@dataclass(frozen=True)
class ServiceConfig:
    """The effective configuration: a value and its origin ("default", the file, a flag)."""

    values: Mapping[str, Any]
    origins: Mapping[str, str]

    def __getitem__(self, key: str) -> Any:
        return self.values[key]


def _not_a_number(s: Setting, value: Any, at: str) -> bool:
    """A choice, a boolean or "auto" checked (True: `value` stands as it is); False for the
    numeric kinds."""
    if s.kind == "choice":
        if value not in s.choices:
            raise BadInputError(f"{at}: expected one of {', '.join(s.choices)}, not {value!r}")
        return True
    if s.kind == "bool":
        if not isinstance(value, bool):
            raise BadInputError(f"{at}: expected true or false, not {value!r}")
        return True
    if s.kind == "number0_auto" and isinstance(value, str):
        if value != TURN_RADIUS_AUTO:
            raise BadInputError(
                f'{at}: expected a number ({s.unit}) or "{TURN_RADIUS_AUTO}", not {value!r}'
            )
        return True
    return False


def _checked(s: Setting, value: Any, where: str) -> Any:
    at = f"{where}: {s.key}"
    if _not_a_number(s, value, at):
        return value
    n = {"number": 0, "number0": 0, "number0_auto": 0, "list3": 3, "list3_0": 3, "list6": 6}[s.kind]
    zero_ok = s.kind in ("number0", "number0_auto", "list3_0")
    items = value if isinstance(value, list) else [value]
    if (n == 0) == isinstance(value, list) or (n and len(items) != n):
        want = "a number" if n == 0 else f"a list of {n} numbers"
        raise BadInputError(f"{at}: expected {want} ({s.unit}), not {value!r}")
    for x in items:
        if (
            isinstance(x, bool)
            or not isinstance(x, int | float)
            or not (math.isfinite(x) and (x >= 0 if zero_ok else x > 0))
        ):
            what = "zero or a positive number" if zero_ok else "a positive number"
            raise BadInputError(f"{at}: {x!r} must be {what} ({s.unit})")
        if (s.most is not None and x > s.most) or (s.least is not None and x < s.least):
            raise BadInputError(f"{at}: {x!r} is out of range: {bounds_text(s)} ({s.unit})")
    return float(items[0]) if n == 0 else tuple(float(x) for x in items)


def read_config_file(path: Path) -> dict[str, Any]:
    """The file's settings by key, checked (BadInputError names the file and the key)."""
    _, data = read_toml(path, "a configuration file (TOML)", error=BadInputError)
    out: dict[str, Any] = {}
    for section, table in data.items():
        if section not in SECTIONS or not isinstance(table, dict):
            home = [x.section for x in SETTINGS if x.name == section]
            if home and not isinstance(table, dict):  # a key written outside its section
                raise BadInputError(
                    f"{path}: key {section!r} outside its section: write it under "
                    f"[{home[0]}] as {home[0]}.{section}"
                )
            raise BadInputError(
                f"{path}: unknown section [{section}] (sections: {', '.join(SECTIONS)})"
            )
        for name, value in table.items():
            s = _BY_KEY.get(f"{section}.{name}")
            if s is None:
                known = ", ".join(x.name for x in SETTINGS if x.section == section)
                raise BadInputError(f"{path}: unknown key {section}.{name} (known: {known})")
            out[s.key] = _checked(s, value, str(path))
    return out


def bounds_text(s: Setting) -> str:
    """The setting's range in words ("at most 89", "in [1, 1000]")."""
    if s.least is not None:
        return f"must be in [{s.least:g}, {s.most:g}]"
    return f"at most {s.most:g}"


def setting_flag(key: str):
    """argparse type of the flag that overrides `key`: the file's bounds, the flag's name."""
    s = _BY_KEY[key]
    assert s.flag is not None and s.kind in ("number", "number0")
    low_open = s.least is None and s.kind == "number"  # "number": > 0; "number0": >= 0
    return number(s.flag, 0.0 if s.least is None else s.least, s.most, lo_open=low_open)


def _flag_value(s: Setting, args: argparse.Namespace) -> Any:
    """The flag's value when the user gave it (its argparse default is None or False)."""
    if s.dest is None:
        return None
    v = getattr(args, s.dest, None)
    if s.dest in ("no_adapt", "no_estimator"):
        return False if v else None
    return v


def resolve(args: argparse.Namespace) -> ServiceConfig:
    """Defaults, then --config, then flags; the gain rule's keys checked against each other."""
    path: Path | None = getattr(args, "config", None)
    from_file = read_config_file(path) if path is not None else {}
    values: dict[str, Any] = {}
    origins: dict[str, str] = {}
    for s in SETTINGS:
        flag = _flag_value(s, args)
        if flag is not None:
            values[s.key], origins[s.key] = flag, f"flag {s.flag}"
        elif s.key in from_file:
            values[s.key], origins[s.key] = from_file[s.key], f"file {path}"
        else:
            values[s.key], origins[s.key] = s.default, "default"
    explicit = [
        k for k in ("controller.K", "controller.C", "controller.Gamma") if values[k] is not None
    ]
    where = f"{path}" if path else "the configuration"
    if values["controller.gains"] == "explicit" and len(explicit) != 3:
        raise BadInputError(
            f'{where}: gains = "explicit" needs controller.K, controller.C and controller.Gamma'
        )
    if values["controller.gains"] != "explicit" and explicit:
        raise BadInputError(
            f'{where}: {", ".join(explicit)} apply only with gains = "explicit" '
            f"(the rule is {values['controller.gains']!r}, {origins['controller.gains']})"
        )
    return ServiceConfig(values=values, origins=origins)


def controller_config(conf: ServiceConfig, veh: Vehicle) -> ControllerConfig:
    """The controller's configuration for `veh` (its state bounds from default_config)."""
    from dataclasses import replace

    from wpt_service.core.controller import PAPER_GAINS, Gains, default_config, scaled_gains

    rule = conf["controller.gains"]
    if rule == "paper":
        gains = PAPER_GAINS
    elif rule == "explicit":
        gains = Gains(
            k=conf["controller.K"],
            c=conf["controller.C"],
            gamma=conf["controller.Gamma"],
            rule="explicit",
        )
    else:
        gains = scaled_gains(
            veh, conf["controller.k"], conf["controller.lambda"], conf["controller.gamma_ratio"]
        )
    cfg = default_config(
        veh,
        loop=conf["controller.loop"],
        adapt=conf["controller.adapt"],
        theta_max=math.radians(conf["controller.theta_max_deg"]),
        u_guard=conf["controller.u_guard_mps"],
        command_filter_s=conf["controller.command_filter_s"],
    )
    return replace(cfg, gains=gains)


#: [estimator] keys -> (EstimatorConfig's noise channels (eta, nu) they set, to SI)
_ESTIMATOR_NOISE = {
    "position_noise_m": ((0, 1), 1.0),
    "depth_noise_m": ((2,), 1.0),
    "attitude_noise_deg": ((3, 4), math.pi / 180.0),
    "heading_noise_deg": ((5,), math.pi / 180.0),
    "velocity_noise_mps": ((6, 7, 8), 1.0),
    "rate_noise_deg_s": ((9, 10, 11), math.pi / 180.0),
}


def estimator_settings(conf: ServiceConfig) -> dict[str, Any]:
    """The [estimator] section as EstimatorConfig's keyword arguments (plain data: a sweep
    sends it to its workers). Noise figures the configuration leaves unset are the
    navigation's (EstimatorConfig.for_navigation); any set fixes all twelve channels, the
    unset ones at zero."""
    out: dict[str, Any] = {
        "enabled": conf["estimator.enabled"],
        "accel_noise": conf["estimator.accel_noise_mps2"],
        "angular_accel_noise": math.radians(conf["estimator.angular_accel_noise_deg_s2"]),
        "compensate_latency": conf["estimator.compensate_latency"],
    }
    given = {k: conf[f"estimator.{k}"] for k in _ESTIMATOR_NOISE}
    if any(v is not None for v in given.values()):
        noise = [0.0] * 12
        for key, (channels, unit) in _ESTIMATOR_NOISE.items():
            for i in channels:
                noise[i] = (given[key] or 0.0) * unit
        out["noise"] = tuple(noise)
    if conf["estimator.velocity_bias_mps"] is not None:
        out["velocity_bias"] = tuple(conf["estimator.velocity_bias_mps"])
    return out


def service_settings(
    conf: ServiceConfig,
    heartbeat_timeout: float,
    cruise_speed: float | None,
    autopilot: str | None = None,
    veh: Vehicle | None = None,
    model_from: str | None = None,
) -> ServiceSettings:
    """wpt run's settings: the configuration's, the heartbeat wait (--timeout), the mission
    file's cruise speed (None: the default, for a vehicle's own mission), --autopilot
    (None: the profile the vehicle's HEARTBEAT names) and where `veh` came from (None: the
    default model, which the vehicle must confirm)."""
    from wpt_service.service.settings import ServiceSettings

    extra: dict[str, Any] = {} if cruise_speed is None else {"cruise_speed": cruise_speed}
    estimator = service_estimator(conf)
    if estimator is not None:
        extra["estimator"] = estimator
    return ServiceSettings(
        autopilot=autopilot,
        model_from=model_from,
        rate=conf["service.rate_hz"],
        heartbeat_timeout=heartbeat_timeout,
        setup_timeout=conf["service.setup_timeout_s"],
        link_timeout=conf["service.link_timeout_s"],
        status_every=conf["service.status_every_s"],
        stale_after=conf["service.stale_telemetry_s"],
        acceptance_radius=conf["guidance.acceptance_radius_m"],
        end_of_mission=conf["guidance.end_of_mission"],
        turn_radius=_turn_radius(conf, veh),
        **extra,
    )


def _turn_radius(conf: ServiceConfig, veh: Vehicle | None) -> float:
    """[guidance] turn_radius_m in m: "auto" is the vehicle's own turning radius."""
    value = conf["guidance.turn_radius_m"]
    if value != TURN_RADIUS_AUTO:
        return float(value)
    if veh is None:
        raise BadInputError('guidance.turn_radius_m = "auto" needs the vehicle (--vehicle)')
    from wpt_service.core.manoeuvres import resolve_turn_radius

    return resolve_turn_radius(value, veh)


def service_estimator(conf: ServiceConfig) -> EstimatorConfig | None:
    """wpt run's state estimator: run when the configuration gives the vehicle's navigation
    figures ([estimator] *_noise_*; a vehicle's telemetry does not carry them) and does not
    switch it off; else None (the controller flies on the telemetry itself)."""
    from wpt_service.core.estimator import EstimatorConfig

    settings = estimator_settings(conf)
    if not settings["enabled"] or "noise" not in settings:
        return None
    cfg = EstimatorConfig(**settings).for_navigation()  # the figures given, the bias bound
    return cfg if cfg.noisy else None


def describe_estimator(conf: ServiceConfig) -> str:
    """wpt run's line on what the controller flies on."""
    if service_estimator(conf) is not None:
        given = [
            f"{k} {conf[f'estimator.{k}']:g}"
            for k in _ESTIMATOR_NOISE
            if conf[f"estimator.{k}"] is not None
        ]
        return "state estimate: on, with the navigation figures " + ", ".join(given)
    if not conf["estimator.enabled"]:
        return "state estimate: off ([estimator] enabled = false): the telemetry itself"
    return (
        "state estimate: not run (the configuration gives no navigation figures: set "
        "[estimator] position_noise_m, heading_noise_deg, ... to filter the telemetry)"
    )


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, tuple):
        return "[" + ", ".join(f"{x:g}" for x in v) + "]"
    return f"{v:g}"


def show(conf: ServiceConfig) -> str:
    """The configuration as TOML, each line commented with unit, origin and meaning; unset
    keys (the explicit gains under another rule) as comments."""
    lines = ["# wpt service configuration (wpt config show)"]
    for section in SECTIONS:
        lines += ["", f"[{section}]"]
        for s in (x for x in SETTINGS if x.section == section):
            v = conf.values[s.key]
            unit = f"{s.unit}; " if s.unit else ""
            if s.most is not None:
                unit += f"{bounds_text(s)}; "
            note = f"  # {unit}{conf.origins[s.key]}: {s.meaning}"
            if v is None:
                lines.append(f"# {s.name} = ...{note}")
            else:
                lines.append(f"{s.name} = {_toml_value(v)}{note}")
    return "\n".join(lines)


def add_config_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--config",
        type=Path,
        metavar="FILE.toml",
        help="service configuration: gains, theta_max, acceptance radius, low-speed guard, "
        "rate, failsafe thresholds (docs/configuration.md); flags override it; "
        "`wpt config show` prints the effective one",
    )


def add_controller_args(p: argparse.ArgumentParser) -> None:
    """--config, --gains and --loop: the configuration file, the controller's gain rule and
    algebraic-loop resolution (flags over the file)."""
    add_config_arg(p)
    p.add_argument(
        "--gains",
        choices=("scaled", "paper"),
        default=None,
        help="scaled from the mass matrix (default) or the paper's literal K=35, C=50, Gamma=10 "
        "(a --config file can also give them explicitly)",
    )
    p.add_argument(
        "--loop",
        choices=LOOP_RESOLUTIONS,
        default=None,
        help="algebraic-loop resolution: exact joint solve (default) or actuator state",
    )


def add_no_adapt_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-adapt", action="store_true", help="switch the adaptive law (41) off")


def add_no_estimator_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--no-estimator",
        action="store_true",
        help="fly on the navigation itself, not on the state estimator's output "
        "(docs/equations.md 4.9)",
    )


def add_rate_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--rate",
        type=setting_flag("service.rate_hz"),
        default=None,
        metavar="HZ",
        help="control rate, Hz (default 50)",
    )


def add_service_args(p: argparse.ArgumentParser) -> None:
    """`wpt run`'s setup and link-loss thresholds."""
    p.add_argument(
        "--setup-timeout",
        type=setting_flag("service.setup_timeout_s"),
        default=None,
        metavar="S",
        help="retry each setup step (origin, upload, stream rate, arm, "
        "OFFBOARD) for up to S seconds, e.g. while the vehicle boots (default 60)",
    )
    p.add_argument(
        "--link-timeout",
        type=setting_flag("service.link_timeout_s"),
        default=None,
        metavar="S",
        help="end the run (exit 1) when the vehicle has been silent this long (default 10)",
    )
    p.add_argument(
        "--status-every",
        type=setting_flag("service.status_every_s"),
        default=None,
        metavar="S",
        help="print a status line every S seconds of vehicle time in flight: the way-point, "
        "the cycles and overruns, the state-to-setpoint p99 since the last line (default "
        "3600; 0: none)",
    )


def cmd_config_show(args: argparse.Namespace) -> int:
    """Print the effective configuration (defaults, --config, flags) as TOML."""
    conf = resolve(args)
    print(show(conf))
    if args.vehicle is not None:
        from wpt_service.core.model import load_vehicle

        veh = load_vehicle(args.vehicle)
        g = controller_config(conf, veh).gains
        print(f"\n# the gains these give for {veh.name}:")
        print(f"#   K     = {', '.join(f'{x:.4g}' for x in g.k)}")
        print(f"#   C     = {', '.join(f'{x:.4g}' for x in g.c)}")
        print(f"#   Gamma = {', '.join(f'{x:.4g}' for x in g.gamma)}")
    return 0


def add_config_commands(sub: Any) -> None:
    """`wpt config show`."""
    p = sub.add_parser(
        "config",
        help="show the effective service configuration",
        description="Commands on the service configuration (--config FILE.toml).",
    )
    csub = p.add_subparsers(dest="config_command", required=True, metavar="COMMAND")
    c = csub.add_parser(
        "show",
        examples=(
            "wpt config show --rate 20 --vehicle remus100"
            "  # the settings wpt run would use, and the gains",
        ),
        help="print the effective configuration and where each value came from",
        description="Print the configuration `wpt simulate` and `wpt run` would use with these "
        "arguments, as TOML: each value with its unit and its origin (default, the --config "
        "file, or a flag). The output is a valid configuration file to start from.",
    )
    add_controller_args(c)
    add_no_adapt_arg(c)
    add_rate_arg(c)
    add_service_args(c)
    c.add_argument(
        "--vehicle",
        type=vehicle_choice("--vehicle"),
        metavar="NAME|FILE.toml",
        help="also print the gains the configuration gives for this vehicle",
    )
    c.set_defaults(func=cmd_config_show)
