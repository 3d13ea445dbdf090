"""Fig.-2-style plots of a run: xy and xz trajectories with the spheres, surge vs u_d, actuators."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display on servers and in CI
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from wpt_service.core.guidance import Waypoint


def plot_run(
    path: str | Path,
    t: np.ndarray,
    eta: np.ndarray,
    nu: np.ndarray,
    u_d: np.ndarray,
    actual: np.ndarray,
    waypoints: Sequence[Waypoint],
    title: str = "",
) -> None:
    """Write a PNG: xy (east-north), xz (north-depth), surge vs u_d, rpm and fin angles."""
    fig = run_figure(t, eta, nu, u_d, actual, waypoints, title)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_figure(
    t: np.ndarray,
    eta: np.ndarray,
    nu: np.ndarray,
    u_d: np.ndarray,
    actual: np.ndarray,
    waypoints: Sequence[Waypoint],
    title: str = "",
) -> Figure:
    """The figure `plot_run` writes (the caller closes it)."""
    fig, ax = plt.subplots(2, 2, figsize=(12, 9))
    wp = np.array([w.position for w in waypoints]) if waypoints else np.zeros((0, 3))
    ax[0, 0].plot(eta[:, 1], eta[:, 0], label="vehicle")
    ax[0, 1].plot(eta[:, 0], eta[:, 2], label="vehicle")
    for i, w in enumerate(waypoints):
        r = w.acceptance_radius
        ax[0, 0].add_patch(plt.Circle((w.east, w.north), r, fill=False, color="tab:red"))
        ax[0, 0].annotate(str(i + 1), (w.east, w.north), textcoords="offset points", xytext=(5, 5))
        ax[0, 1].add_patch(plt.Circle((w.north, w.down), r, fill=False, color="tab:red"))
    if len(wp):
        ax[0, 0].plot(wp[:, 1], wp[:, 0], "r+", label="way-points")
        ax[0, 1].plot(wp[:, 0], wp[:, 2], "r+", label="way-points")
    ax[0, 0].set(xlabel="east y [m]", ylabel="north x [m]", title="xy trajectory")
    ax[0, 0].set_aspect("equal", adjustable="datalim")
    ax[0, 1].set(xlabel="north x [m]", ylabel="depth z [m]", title="xz trajectory")
    ax[0, 1].invert_yaxis()
    ax[0, 0].legend(loc="best")
    ax[1, 0].plot(t, nu[:, 0], label="u")
    ax[1, 0].plot(t, u_d, "--", label="u_d")
    ax[1, 0].set(xlabel="t [s]", ylabel="surge [m/s]", title="surge speed")
    ax[1, 0].legend(loc="best")
    ax[1, 1].plot(t, np.degrees(actual[:, 1]), label="rudder [deg]")
    ax[1, 1].plot(t, np.degrees(actual[:, 2]), label="dive planes [deg]")
    ax2 = ax[1, 1].twinx()
    ax2.plot(t, actual[:, 0], "k:", label="propeller [rpm]")
    ax2.set_ylabel("rpm")
    ax[1, 1].set(xlabel="t [s]", ylabel="fin angle [deg]", title="actuators")
    # one legend for both axes, below the panel: inside, it covers the traces it names
    handles = ax[1, 1].get_legend_handles_labels()[0] + ax2.get_legend_handles_labels()[0]
    ax[1, 1].legend(
        handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3, frameon=False
    )
    for a in ax.flat:
        a.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
