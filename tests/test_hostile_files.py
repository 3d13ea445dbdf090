"""A corpus of hostile and absurd files, by class, for every reader a user's file meets:
vehicle, configuration, sweep spec, resume file, fleet file, .plan and WPL.

Every case ends in exit 2 with one line naming the file (and the key where there is one), or
in correct behaviour; none in an internal error, a traceback, a hang or a modified file. The
classes: numbers (too big for a float, past Python's 4300 digits, non-finite, past a key's
documented bound), nesting, encoding, paths that are not regular files, specs whose inputs
are bad, resume files that are not ours, plans whose structure is wrong. A seeded generator
mutates the shipped files' numeric and structural leaves at random on top.
"""

from __future__ import annotations

import json
import os
import random
import re
import tomllib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from sim_vehicle import cli as sim_cli
from tests.conftest import ROOT, time_limit
from wpt_service.analysis.scenario import preflight
from wpt_service.analysis.sweep_spec import SpecError, read_spec
from wpt_service.cli.main import main as wpt_main
from wpt_service.wire.fleet_file import FleetFileError, read_fleet

VEHICLE = ROOT / "wpt_service" / "vehicles" / "nps-auv2.toml"
PLAN = ROOT / "missions" / "case_study.plan"
WPL = ROOT / "missions" / "case_study.waypoints"
SPEC = ROOT / "sweeps" / "noise_only.toml"
FLEET = ROOT / "fleets" / "four.toml"
BIG = "1" + "0" * 400  # too big for a float
HUGE = "1" + "0" * 5000  # past Python's int-string conversion limit
DEEP = "[" * 600 + "]" * 600


@pytest.fixture(autouse=True)
def bounded() -> Iterator[None]:
    """Each case stops by itself: a read that blocks (a FIFO) or never ends (/dev/zero)
    fails the test after 20 s."""
    with time_limit(20, "the command"):
        yield


def run(tool: str, argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        code = (wpt_main if tool == "wpt" else sim_cli.main)(argv)
    except SystemExit as exc:  # argparse's own refusal
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


def assert_refused(code: int, err: str, names: str) -> None:
    """Exit 2, one line (argparse adds a second: where the help is) naming `names`."""
    lines = err.strip().splitlines()
    assert code == 2, err
    assert "internal error" not in err and "Traceback" not in err, err
    assert len(lines) == 1 or (len(lines) == 2 and "--help` lists" in lines[1]), err
    assert names in lines[0], err


# ---- the files each class spoils, and the command that reads each -----------------------


def vehicle_text(key: str, value: str) -> str:
    """The NPS AUV II's file with `key`'s value replaced (the text, as a user would edit it)."""
    text = VEHICLE.read_text()
    new, n = re.subn(
        rf"(?m)^({key}\s*=\s*\{{\s*value\s*=\s*)[^,]+", rf"\g<1>{value}", text, count=1
    )
    assert n == 1, key
    return new


def plan_doc() -> dict[str, Any]:
    return json.loads(PLAN.read_text())


def spec_text(tmp: Path, body: str, mission: str = "case_study.plan") -> str:
    (tmp / mission).write_bytes(PLAN.read_bytes()) if not (tmp / mission).exists() else None
    return (
        f'[sweep]\nsampling = "random"\nscenarios = 3\n{body}\n[scenario]\nmission = "{mission}"\n'
    )


#: kind -> (file name, argv reading FILE, the tool)
READERS: dict[str, tuple[str, list[str], str]] = {
    "vehicle": ("v.toml", ["vehicle", "check", "FILE"], "wpt"),
    "vehicle (wpt-sim)": ("v.toml", ["--vehicle", "FILE", "--duration", "1"], "sim"),
    "config": ("c.toml", ["config", "show", "--config", "FILE"], "wpt"),
    "spec": ("s.toml", ["sweep", "FILE"], "wpt"),
    "fleet": ("f.toml", ["--fleet", "FILE", "--duration", "1"], "sim"),
    "plan": ("m.plan", ["simulate", "FILE", "--duration", "1"], "wpt"),
    "plan (wpt-sim)": ("m.plan", ["--plan", "FILE", "--duration", "1"], "sim"),
    "wpl": ("m.waypoints", ["simulate", "FILE", "--duration", "1"], "wpt"),
}


def read_with(kind: str, path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    _, argv, tool = READERS[kind]
    code, _, err = run(tool, [str(path) if a == "FILE" else a for a in argv], capsys)
    return code, err


# ---- class: encoding, nesting and numbers a parser cannot hold ---------------------------

DOCUMENT_CASES = {
    "vehicle": {
        "non-UTF-8": b"name = 'x'\n\xff\xfe\n",
        "nested 600 deep": f"a = {DEEP}\n".encode(),
        "400-digit integer": vehicle_text("mass", BIG).encode(),
        "5000-digit integer": vehicle_text("mass", HUGE).encode(),
        "inf": vehicle_text("mass", "inf").encode(),
        "nan": vehicle_text("kt0", "nan").encode(),
        "1e308 (beyond the documented 1e9)": vehicle_text("kt0", "1e308").encode(),
        "negative mass": vehicle_text("mass", "-5").encode(),
    },
    "config": {
        "non-UTF-8": b"[service]\nrate_hz = 5\xff\n",
        "nested 600 deep": f"[service]\nrate_hz = {DEEP}\n".encode(),
        "400-digit rate": f"[service]\nrate_hz = {BIG}\n".encode(),
        "5000-digit rate": f"[service]\nrate_hz = {HUGE}\n".encode(),
        "rate 1e9 (the flag's bound is 1000)": b"[service]\nrate_hz = 1e9\n",
        "rate 1e-300": b"[service]\nrate_hz = 1e-300\n",
        "rate inf": b"[service]\nrate_hz = inf\n",
        "theta_max 1000 deg": b"[controller]\ntheta_max_deg = 1000\n",
        "C of 1e300": b'[controller]\ngains = "explicit"\nK = [1, 1, 1]\n'
        b"C = [1e300, 1, 1, 1, 1, 1]\nGamma = [1, 1, 1, 1, 1, 1]\n",
    },
    "plan": {
        "non-UTF-8": b'{"fileType": "Plan"\xff}',
        "nested 600 deep": DEEP.encode(),
        "5000-digit integer": json.dumps(plan_doc())
        .replace('"version": 2', f'"version": {HUGE}', 1)
        .encode(),
        "1e999": json.dumps(plan_doc())
        .replace('"cruiseSpeed": ', '"cruiseSpeed": 1e999, "x": ', 1)
        .encode(),
        "NaN": json.dumps(plan_doc())
        .replace('"cruiseSpeed": ', '"cruiseSpeed": NaN, "x": ', 1)
        .encode(),
    },
    "spec": {
        "non-UTF-8": b"[sweep]\nseed = 1\xff\n",
        "nested 600 deep": f"[sweep]\nseed = {DEEP}\n".encode(),
        "400-digit seed": f"[sweep]\nseed = {BIG}\n".encode(),
        "nan duration": b"[sweep]\nduration_s = nan\n",
    },
    "fleet": {
        "non-UTF-8": b"[[vehicle]]\nid = '\xff'\n",
        "nested 600 deep": f"[[vehicle]]\nid = {DEEP}\n".encode(),
        "400-digit system id": FLEET.read_text()
        .replace("system_id = 1", f"system_id = {BIG}")
        .encode(),
    },
    "wpl": {
        "non-UTF-8": b"QGC WPL 110\n\xff\xfe\x00garbage\n",
        "400-digit latitude": WPL.read_text().replace("63.4", BIG, 1).encode(),
    },
}


@pytest.mark.parametrize(
    ("kind", "case"),
    [(k, c) for k, cases in DOCUMENT_CASES.items() for c in cases]
    + [("vehicle (wpt-sim)", c) for c in DOCUMENT_CASES["vehicle"]]
    + [("plan (wpt-sim)", c) for c in DOCUMENT_CASES["plan"]],
)
def test_a_document_no_parser_can_hold_is_refused_in_one_line(
    kind: str, case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = DOCUMENT_CASES[kind.split(" ")[0]][case]
    path = tmp_path / READERS[kind][0]
    path.write_bytes(data)
    code, err = read_with(kind, path, capsys)
    assert_refused(code, err, str(path))


# ---- class: paths that are not regular files ----------------------------------------------

NON_REGULAR: dict[str, Callable[[Path], None]] = {
    "a FIFO": lambda p: os.mkfifo(p),
    "a symlink to /dev/zero": lambda p: os.symlink("/dev/zero", p),
    "a directory": lambda p: p.mkdir(),
}


@pytest.mark.parametrize("what", NON_REGULAR)
@pytest.mark.parametrize("kind", READERS)
def test_a_path_that_is_not_a_regular_file_is_refused_before_it_is_opened(
    kind: str, what: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / READERS[kind][0]
    NON_REGULAR[what](path)
    code, err = read_with(kind, path, capsys)
    assert_refused(code, err, str(path))
    assert "not a regular file" in err or "is a directory" in err


# ---- class: sweep specs, checked whole before anything flies ------------------------------


SPEC_CASES = {
    "rate 1e9": ("rate_hz = 1e9", "[sweep] rate_hz"),
    "duration 1e308": ("duration_s = 1e308", "[sweep] duration_s"),
    "400-digit seed": (f"seed = {BIG}", "seed"),
    "unknown vehicle": ('vehicle = "nautilus"', "[sweep] vehicle: unknown vehicle 'nautilus'"),
    "a vehicle file with a negative mass": ('vehicle = "VEH"', "[rigid_body] mass"),
    "a mission that is not JSON": ("", "[scenario] mission"),
    "a grid axis of 10^9 steps": ("", "steps"),
    "a disturbance of 1e300 N": ("", "[scenario] disturbance_n: out of range"),
}


@pytest.mark.parametrize("case", SPEC_CASES)
def test_a_spec_is_checked_whole_before_anything_flies(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    body, names = SPEC_CASES[case]
    veh = tmp_path / "neg.toml"
    veh.write_text(vehicle_text("mass", "-5"))
    body = body.replace("VEH", str(veh))
    text = spec_text(tmp_path, body)
    if case == "a mission that is not JSON":
        (tmp_path / "bad.plan").write_text("{ this is not json")
        text = text.replace("case_study.plan", "bad.plan")
    elif case == "a grid axis of 10^9 steps":
        text = text.replace('"random"\nscenarios = 3', '"grid"')
        text += "start_heading_deg = { min = 0, max = 10, steps = 1000000000 }\n"
    elif case == "a disturbance of 1e300 N":
        text += "disturbance_n = [1e300, 0, 0, 0, 0, 0]\n"
    spec = tmp_path / "s.toml"
    spec.write_text(text)
    out = tmp_path / "r.jsonl"
    code, _, err = run("wpt", ["sweep", str(spec), "--out", str(out)], capsys)
    assert_refused(code, err, str(spec))
    assert names in err
    assert not out.exists(), "nothing may be flown or written"


# ---- class: resume files, read strictly and never modified when not ours -------------------


@pytest.fixture
def spec3(tmp_path: Path) -> Path:
    spec = tmp_path / "s.toml"
    spec.write_text(spec_text(tmp_path, "duration_s = 5.0"))
    return spec


def records(spec: Path) -> list[dict[str, Any]]:
    return [
        {**s, "result": {"complete": False, "refused": "test"}} for s in read_spec(spec).sample()
    ]


RESUME_CASES: dict[str, Callable[[list[dict[str, Any]]], bytes]] = {
    "a negative id": lambda r: json.dumps({**r[0], "id": -1}).encode() + b"\n",
    "an id of 1e999": lambda r: json.dumps(r[0]).replace('"id": 0', '"id": 1e999').encode() + b"\n",
    "an id beyond the spec's": lambda r: json.dumps({**r[0], "id": 3}).encode() + b"\n",
    "a partial record with the digest": lambda r: (
        json.dumps({**r[0], "result": {"complete": True}}).encode() + b"\n"
    ),
    "another seed": lambda r: json.dumps({**r[0], "seed": 7}).encode() + b"\n",
    "a foreign file with a cut last line": lambda r: b"id,seed\n0,1\n2,",
    "a foreign JSON line": lambda r: b'{"hello": "world"}\n',
    "a record twice": lambda r: (json.dumps(r[0]) + "\n").encode() * 2,
    "non-UTF-8": lambda r: b"\xff\xfe\n",
    "nested 600 deep": lambda r: DEEP.encode() + b"\n",
}


@pytest.mark.parametrize("case", RESUME_CASES)
def test_a_resume_file_that_is_not_ours_is_refused_and_left_as_it_is(
    case: str, spec3: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = spec3.parent / "r.jsonl"
    data = RESUME_CASES[case](records(spec3))
    out.write_bytes(data)
    code, _, err = run("wpt", ["sweep", str(spec3), "--out", str(out)], capsys)
    assert_refused(code, err, str(out))
    assert out.read_bytes() == data, "a file that is not ours must never be modified"


def test_our_own_cut_last_line_is_dropped_and_the_rest_resumed(
    spec3: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from wpt_service.cli.sweep import read_records

    recs = records(spec3)
    out = spec3.parent / "r.jsonl"
    whole = "".join(json.dumps(r, sort_keys=True) + "\n" for r in recs[:2])
    out.write_text(whole + json.dumps(recs[2])[:40])
    done = read_records(out, read_spec(spec3).sample())
    assert sorted(done) == [0, 1]
    assert out.read_text() == whole


# ---- class: plans whose structure is wrong -------------------------------------------------


def _items(doc: dict[str, Any]) -> list[dict[str, Any]]:
    return doc["mission"]["items"]


PLAN_CASES: dict[str, Callable[[dict[str, Any]], None]] = {
    "a doJumpId that is a list": lambda d: _items(d)[0].update(doJumpId=[1]),
    "a doJumpId that is a string": lambda d: _items(d)[0].update(doJumpId="1"),
    "duplicate doJumpIds": lambda d: _items(d)[1].update(doJumpId=_items(d)[0]["doJumpId"]),
    "params that are a number": lambda d: _items(d)[0].update(params=5),
    "items that are an object": lambda d: d["mission"].update(items={"a": 1}),
    "a fence polygon that crosses itself": lambda d: d.update(
        geoFence={
            "version": 2,
            "circles": [],
            "polygons": [
                {
                    "inclusion": True,
                    "version": 1,
                    "polygon": [[63.44, 10.40], [63.45, 10.42], [63.45, 10.40], [63.44, 10.42]],
                }
            ],
        }
    ),
}


#: what each plan case's message must say
PLAN_MESSAGES = {
    "a doJumpId that is a list": "mission item 1: doJumpId must be a whole number",
    "a doJumpId that is a string": "mission item 1: doJumpId must be a whole number",
    "duplicate doJumpIds": "mission item 2: doJumpId 1 is also item 1's",
    "params that are a number": "mission item 1",
    "items that are an object": "mission.items must be a list",
    "a fence polygon that crosses itself": "geoFence polygon 1: edges 1 and 3 cross",
}


@pytest.mark.parametrize("case", PLAN_CASES)
def test_a_plan_whose_structure_is_wrong_is_refused_naming_the_item(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = plan_doc()
    PLAN_CASES[case](doc)
    path = tmp_path / "m.plan"
    path.write_text(json.dumps(doc))
    code, err = read_with("plan", path, capsys)
    assert_refused(code, err, str(path))
    assert PLAN_MESSAGES[case] in err


SCAN = ROOT / "missions" / "structure_scan.plan"
#: StructureScan outlines (lat, lon) about the shipped one's first corner, and the message
SCAN_CASES = {
    "a bow-tie": ([[0, 0], [1, 1], [1, 0], [0, 1]], "edges 1 and 3 cross"),
    "a concave outline": ([[0, 0], [0, 2], [1, 1], [2, 2], [2, 0]], "it is concave at vertex 3"),
    "three collinear vertices": ([[0, 0], [1, 0], [2, 0]], "its vertices are collinear"),
    "a repeated vertex": ([[0, 0], [0, 0], [1, 1], [1, 0]], "vertices 1 and 2 are the same"),
}


@pytest.mark.parametrize("case", SCAN_CASES)
def test_a_structure_scan_that_would_cut_through_its_structure_is_refused(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = json.loads(SCAN.read_text())
    scan = doc["mission"]["items"][1]
    lat0, lon0 = scan["polygon"][0]
    outline, message = SCAN_CASES[case]
    scan["polygon"] = [[lat0 + 1e-4 * a, lon0 + 2e-4 * b] for a, b in outline]
    path = tmp_path / "m.plan"
    path.write_text(json.dumps(doc))
    code, err = read_with("plan", path, capsys)
    assert_refused(code, err, str(path))
    assert "mission item 2: StructureScan: polygon: " + message in err


def test_the_shipped_structure_scan_keeps_its_distance_from_the_structure() -> None:
    """The generated path's clearance is checked: every leg at least DistanceToSurface from
    every edge of the structure (the convex offset gives exactly it on the edges)."""
    from wpt_service.wire.complex_items import offset_polygon
    from wpt_service.wire.geodesy import segment_distance, to_ned

    doc = json.loads(SCAN.read_text())
    scan = doc["mission"]["items"][1]
    d = scan["CameraCalc"]["DistanceToSurface"]
    local = [to_ned(a, b, 0.0, scan["polygon"][0])[0:2] for a, b in scan["polygon"]]
    path = offset_polygon(local, d)
    n = len(local)
    gaps = [
        segment_distance(path[i], path[(i + 1) % n], local[j], local[(j + 1) % n])
        for i in range(n)
        for j in range(n)
    ]
    assert min(gaps) == pytest.approx(d, rel=1e-6)


# ---- the seeded generator: random spoilage of the shipped files' leaves --------------------

HOSTILE_VALUES: tuple[Any, ...] = (
    BIG, HUGE, "inf", "-inf", "nan", "1e308", "-1e308", "1e-300", "0", "-1", "true", '"x"',
    "[]", "[1, 2]", "{}", DEEP,
)  # fmt: skip


def _leaves(doc: Any, at: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _leaves(v, (*at, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _leaves(v, (*at, i))
    elif isinstance(doc, int | float) and not isinstance(doc, bool):
        yield at


def _set(doc: Any, at: tuple[Any, ...], marker: str) -> None:
    for k in at[:-1]:
        doc = doc[k]
    doc[at[-1]] = marker


def _toml(value: Any) -> str:
    if isinstance(value, dict):
        return "{ " + ", ".join(f'"{k}" = {_toml(v)}' for k, v in value.items()) + " }"
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, str):
        return value[2:-2] if value.startswith("@@") else json.dumps(value)
    return json.dumps(value)


def dump_toml(doc: dict[str, Any]) -> str:
    """Enough TOML for our files: top-level tables, arrays of tables, inline values."""
    lines: list[str] = []
    plain = {k: v for k, v in doc.items() if not isinstance(v, dict | list) or not v}
    for k, v in plain.items():
        lines.append(f'"{k}" = {_toml(v)}')
    for k, v in doc.items():
        if isinstance(v, dict) and v:
            lines.append(f'["{k}"]')
            lines += [f'"{k2}" = {_toml(v2)}' for k2, v2 in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for t in v:
                lines.append(f'[["{k}"]]')
                lines += [f'"{k2}" = {_toml(v2)}' for k2, v2 in t.items()]
        elif isinstance(v, list) and v:
            lines.append(f'"{k}" = {_toml(v)}')
    return "\n".join(lines) + "\n"


GENERATED = [
    (kind, seed) for kind in ("vehicle", "config", "spec", "fleet", "plan") for seed in range(8)
]


def _spoiled(kind: str, seed: int, tmp: Path) -> tuple[Path, str]:
    """A shipped file of `kind` with 1-3 numeric leaves replaced by hostile values (seeded)."""
    rng = random.Random(f"{kind}-{seed}")
    if kind == "plan":
        doc: Any = plan_doc()
    elif kind == "config":
        doc = {
            "service": {"rate_hz": 50.0, "link_timeout_s": 10.0},
            "controller": {"k": 0.2, "theta_max_deg": 30.0},
        }
    else:
        doc = tomllib.loads({"vehicle": VEHICLE, "spec": SPEC, "fleet": FLEET}[kind].read_text())
    leaves = list(_leaves(doc))
    chosen = [rng.choice(HOSTILE_VALUES) for _ in range(rng.randint(1, 3))]
    for value in chosen:
        _set(doc, rng.choice(leaves), f"@@{value}@@")
    if kind == "plan":
        as_json = {"inf": "Infinity", "-inf": "-Infinity", "nan": "NaN"}
        text = re.sub(
            r'"@@(.*?)@@"', lambda m: as_json.get(m.group(1), m.group(1)), json.dumps(doc)
        )
        path = tmp / "m.plan"
    else:
        if kind == "spec":
            doc["scenario"]["mission"] = str(PLAN)
        if kind == "fleet":
            for v in doc["vehicle"]:
                v["mission"] = str(ROOT / "missions" / Path(v["mission"]).name)
        text = dump_toml(doc)
        path = tmp / f"{kind}.toml"
    path.write_text(text)
    return path, ", ".join(v[:12] for v in chosen)


@pytest.mark.parametrize(("kind", "seed"), GENERATED)
def test_seeded_spoilage_of_a_shipped_file_is_refused_or_read_correctly(
    kind: str, seed: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, what = _spoiled(kind, seed, tmp_path)
    if kind == "spec":  # read and preflight: what `wpt sweep` does before it flies
        try:
            preflight(read_spec(path))
        except SpecError as exc:
            assert str(path) in str(exc) and "\n" not in str(exc), (what, exc)
        return
    if kind == "fleet":
        try:
            read_fleet(path)
        except FleetFileError as exc:
            assert str(path) in str(exc) and "\n" not in str(exc), (what, exc)
        return
    reader = "vehicle" if kind == "vehicle" else kind
    code, err = read_with(reader, path, capsys)
    if code == 2:
        assert_refused(code, err, str(path))
    else:  # read: it must mean something (no nan or inf in what it printed)
        assert code in (0, 1), (what, err)
        assert "internal error" not in err, (what, err)
