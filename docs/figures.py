"""Draw the documentation's figures into docs/images/ from their sources (`make figures`):

- each docs/figures/NAME.mmd, a Mermaid diagram (the architecture, the hand-over), becomes
  docs/images/NAME.svg. Mermaid (npm, pinned in docs/figures/package-lock.json) draws it in
  headless Chromium (docs/check_browser.Chromium), so the site shows a static SVG and loads no
  script for it;
- los-geometry.svg is drawn by matplotlib from the guidance's own `los_angles`, eq. (15)-(16);
- case_study.sweep.png is `wpt sweep sweeps/case_study.toml`'s own picture (240 scenarios,
  seeded: the same picture each time), which takes a few minutes; `--no-sweep` leaves it.

docs/images/figures.json records the SHA-256 of each figure's sources, so that a test can tell
a figure older than what it shows (tests/test_docs.py). Run: python docs/figures.py [--no-sweep]
"""

from __future__ import annotations

import hashlib
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
IMAGES = DOCS / "images"
RECORD = IMAGES / "figures.json"
MERMAID = DOCS / "figures" / "node_modules" / "mermaid" / "dist" / "mermaid.min.js"
#: what each generated figure is drawn from, besides this file
LOS_SOURCES = ("wpt_service/core/guidance.py", "wpt_service/core/kinematics.py")
SWEEP_SOURCES = ("sweeps/case_study.toml", "missions/case_study.plan")
MERMAID_CONFIG = {
    "startOnLoad": False,
    "theme": "neutral",
    "securityLevel": "strict",
    "flowchart": {"htmlLabels": False, "curve": "basis"},
    "sequence": {"mirrorActors": False, "messageFontSize": 14, "noteFontSize": 13},
    "fontFamily": "DejaVu Sans, Verdana, Arial, sans-serif",
}


def sources_of(figure: str) -> list[str]:
    """The files (relative to the repository) a figure is drawn from."""
    own = ["docs/figures.py"]
    if figure.endswith(".svg") and (DOCS / "figures" / figure.replace(".svg", ".mmd")).exists():
        return [
            *own,
            f"docs/figures/{figure.replace('.svg', '.mmd')}",
            "docs/figures/package-lock.json",
        ]
    if figure == "los-geometry.svg":
        return [*own, *LOS_SOURCES]
    if figure == "case_study.sweep.png":
        return list(SWEEP_SOURCES)
    raise KeyError(figure)


def digest(figure: str) -> str:
    h = hashlib.sha256()
    for name in sources_of(figure):
        h.update(name.encode() + b"\0" + (ROOT / name).read_bytes())
    return h.hexdigest()


def figures() -> list[str]:
    """Every figure this draws."""
    diagrams = sorted(p.with_suffix(".svg").name for p in (DOCS / "figures").glob("*.mmd"))
    return [*diagrams, "los-geometry.svg", "case_study.sweep.png"]


def draw_diagrams(binary: str) -> list[str]:
    """Every docs/figures/*.mmd as an SVG, drawn by Mermaid in Chromium."""
    sys.path.insert(0, str(DOCS))
    from check_browser import Chromium

    if not MERMAID.exists():
        raise SystemExit(
            "figures: no Mermaid in docs/figures/node_modules: npm ci --prefix docs/figures"
        )
    drawn = []
    with tempfile.TemporaryDirectory() as tmp:
        page = Path(tmp) / "draw.html"
        page.write_text(f'<html><body><script src="{MERMAID.as_uri()}"></script></body></html>')
        browser = Chromium(binary)
        try:
            _, session = browser.new_tab()
            error = browser.load(session, page.as_uri())
            if error:
                raise SystemExit(f"figures: Mermaid's page does not load: {error}")
            for source in sorted((DOCS / "figures").glob("*.mmd")):
                script = (
                    f"mermaid.initialize({json.dumps(MERMAID_CONFIG)});"
                    f"mermaid.render('figure', {json.dumps(source.read_text())}).then(r => r.svg)"
                )
                reply = browser.evaluate(session, script)
                if "exceptionDetails" in reply:
                    detail = reply["exceptionDetails"].get("exception", {}).get("description")
                    raise SystemExit(f"figures: {source.name}: Mermaid refused it: {detail}")
                # Mermaid serialises its labels' line breaks as HTML (<br>): in a file of its
                # own the SVG is XML, where an element must be closed
                svg = re.sub(r"<br\s*>", "<br/>", reply["result"]["value"])
                out = IMAGES / source.with_suffix(".svg").name
                out.write_text(svg + "\n")
                drawn.append(out.name)
        finally:
            browser.close()
    return drawn


def draw_los_geometry() -> str:
    """The LOS angles (15)-(16) toward a way-point, in plan and in elevation, computed by the
    guidance itself for one vehicle state on the case study's first leg."""
    import math

    import matplotlib

    matplotlib.use("Agg")
    matplotlib.rcParams["svg.hashsalt"] = "wpt"  # the same ids in the SVG each time
    import matplotlib.pyplot as plt

    from wpt_service.core.guidance import DEFAULT_THETA_MAX_RAD, los_angles

    wp_prev = (0.0, 0.0, 0.0)
    wp = (120.0, 80.0, 25.0)  # north, east, down: m
    eta = (30.0, 42.0, 4.0, 0.0, math.radians(-4.0), math.radians(20.0))
    nu = (2.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    los = los_angles((*wp, 4.0, 2.0, 0.0, 0.0), eta, nu, eta[5], DEFAULT_THETA_MAX_RAD)
    theta_d, psi_d = float(los.theta_d), float(los.psi_d)
    fig, (plan, side) = plt.subplots(1, 2, figsize=(10.0, 4.4), width_ratios=(1.15, 1.0))
    # plan: east to the right, north up, as on a chart
    plan.plot([wp_prev[1], wp[1]], [wp_prev[0], wp[0]], color="0.6", ls="--", lw=1)
    plan.plot([eta[1], wp[1]], [eta[0], wp[0]], color="C0", lw=1.6)
    plan.add_patch(plt.Circle((wp[1], wp[0]), 4.0, fill=False, color="C2", lw=1))
    plan.plot(wp[1], wp[0], "o", color="C2")
    plan.annotate(
        "way-point $p_d$, its sphere\nof acceptance 4 m",
        (wp[1], wp[0]),
        (wp[1] - 70, wp[0] + 2),
        fontsize=9,
    )
    plan.plot(eta[1], eta[0], "s", color="k")
    plan.annotate("vehicle $p$", (eta[1], eta[0]), (eta[1] + 4, eta[0] - 9), fontsize=9)
    head = 30.0
    plan.annotate("", (eta[1] + head * math.sin(eta[5]), eta[0] + head * math.cos(eta[5])),
                  (eta[1], eta[0]), arrowprops={"arrowstyle": "->", "color": "k"})  # fmt: skip
    plan.text(eta[1] + head * math.sin(eta[5]) + 2, eta[0] + head * math.cos(eta[5]) - 6,
              r"heading $\psi$", fontsize=9, ha="left")  # fmt: skip
    plan.plot([eta[1], eta[1]], [eta[0], eta[0] + 48], color="0.3", lw=0.8)
    plan.text(eta[1], eta[0] + 49, "north", fontsize=8, ha="center", va="bottom")
    arc = [i / 40 * psi_d for i in range(41)]
    plan.plot(
        [eta[1] + 40 * math.sin(a) for a in arc],
        [eta[0] + 40 * math.cos(a) for a in arc],
        color="C0",
        lw=1,
    )
    plan.text(
        eta[1] - 3,
        eta[0] + 42,
        rf"$\psi_d$ = {math.degrees(psi_d):.1f}°  (16)",
        color="C0",
        fontsize=9,
        ha="right",
    )
    slope = math.degrees(math.atan2(wp[0] - eta[0], wp[1] - eta[1]))
    plan.text(
        eta[1] + 27,
        eta[0] + 52,
        "line of sight",
        color="C0",
        fontsize=9,
        rotation=slope,
        ha="center",
    )
    plan.set(xlabel="east (m)", ylabel="north (m)", title="In plan: heading to the way-point")
    plan.set_aspect("equal")
    plan.set_xlim(-10, 115)
    plan.set_ylim(-5, 135)
    # elevation: horizontal distance along the line of sight, depth down
    dist = math.hypot(wp[0] - eta[0], wp[1] - eta[1])
    side.plot([0, dist], [eta[2], wp[2]], color="C0", lw=1.6)
    side.plot(dist, wp[2], "o", color="C2")
    side.plot(0, eta[2], "s", color="k")
    side.plot([0, dist * 0.45], [eta[2], eta[2]], color="0.3", lw=0.8)
    side.text(dist * 0.46, eta[2], "level", fontsize=8, va="center")
    theta_los = math.atan2(eta[2] - wp[2], dist)  # (15) before the bound: z - z_d over distance
    # the figure draws the guidance's own numbers: the line of sight is what (15)-(16) bound
    assert abs(math.atan2(wp[1] - eta[1], wp[0] - eta[0]) - psi_d) < 1e-9, "psi_d: (16) changed"
    assert (
        abs(theta_d - DEFAULT_THETA_MAX_RAD * math.tanh(theta_los / DEFAULT_THETA_MAX_RAD)) < 1e-9
    )
    arc = [i / 40 * theta_d for i in range(41)]  # the commanded pitch, inside the line of sight
    side.plot(
        [30 * math.cos(a) for a in arc], [eta[2] - 30 * math.sin(a) for a in arc], color="C0", lw=1
    )
    side.text(32, eta[2] + 6,
              rf"$\theta_d$ = {math.degrees(theta_d):.1f}°  (15)" "\n"
              rf"the line of sight's {math.degrees(theta_los):.1f}°, bounded:" "\n"
              rf"$\theta_{{max}}\,\tanh(\theta_{{los}}/\theta_{{max}})$",
              color="C0", fontsize=9)  # fmt: skip
    side.annotate("way-point $p_d$", (dist, wp[2]), (dist - 30, wp[2] + 5), fontsize=9)
    side.annotate("vehicle $p$", (0, eta[2]), (2, eta[2] - 3), fontsize=9)
    side.set(xlabel="distance along the line of sight (m)", ylabel="depth (m)",
             title="In elevation: pitch to the way-point")  # fmt: skip
    side.set_xlim(-5, dist + 10)
    side.set_ylim(wp[2] + 10, -5)
    for ax in (plan, side):
        ax.grid(True, color="0.9")
        ax.spines[["top", "right"]].set_visible(False)
    fig.suptitle(
        "Line-of-sight guidance (15)-(16), computed by wpt_service.core.guidance.los_angles",
        fontsize=10,
    )
    fig.tight_layout()
    out = IMAGES / "los-geometry.svg"
    fig.savefig(out, metadata={"Date": None})  # no date: the same state draws the same file
    plt.close(fig)
    return out.name


def draw_sweep() -> str:
    """The robustness sweep's own picture (wpt sweep), records in a temporary directory."""
    out = IMAGES / "case_study.sweep.png"
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "wpt_service.cli", "sweep", "sweeps/case_study.toml",
               "-o", f"{tmp}/case_study.jsonl", "--plot", str(out)]  # fmt: skip
        subprocess.run(cmd, cwd=ROOT, check=True)
    return out.name


def main(argv: list[str]) -> int:
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(DOCS))
    from check_browser import find_chromium

    binary = find_chromium()
    if binary is None:
        print(
            "figures: no Chromium here (apt-get install chromium, or set CHROMIUM)", file=sys.stderr
        )
        return 1
    drawn = [*draw_diagrams(binary), draw_los_geometry()]
    if "--no-sweep" not in argv:
        drawn.append(draw_sweep())
    record = json.loads(RECORD.read_text()) if RECORD.exists() else {}
    record.update({name: digest(name) for name in drawn})
    RECORD.write_text(json.dumps(dict(sorted(record.items())), indent=2) + "\n")
    print(f"figures: drew {', '.join(drawn)} into {IMAGES.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
