"""Plots of simulation results (matplotlib, written to files)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from ngfmu.variables import DAY, RAD_TO_ARCSEC


def plot_axis_trajectory(time: np.ndarray, k: np.ndarray, drift_angle: np.ndarray,
                         path: str | Path, title: str = "Rotor axis drift") -> Path:
    """The axis tip on the unit sphere, its track in (sigma, rho) and its drift angle.

    ``time`` in seconds, ``k`` an (n, 3) array of unit vectors in the inertial frame,
    ``drift_angle`` in radians.
    """
    path = Path(path)
    fig = plt.figure(figsize=(15, 5))
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    u, v = np.mgrid[0 : 2 * np.pi : 37j, 0 : np.pi : 19j]
    ax.plot_wireframe(np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v),
                      color="0.85", linewidth=0.5)
    ax.plot(k[:, 0], k[:, 1], k[:, 2], color="C0", linewidth=1.2, label="axis tip")
    ax.scatter(*k[0], color="C2", s=30, label="start")
    ax.scatter(*k[-1], color="C3", s=30, label="end")
    ax.set_xlabel(r"$\xi_1$")
    ax.set_ylabel(r"$\xi_2$")
    ax.set_zlabel(r"$\xi_3$ (Earth's axis)")
    ax.set_box_aspect((1, 1, 1))
    ax.legend(loc="upper left", fontsize="small")
    ax.set_title("Axis on the unit sphere (inertial frame)")

    track = fig.add_subplot(1, 3, 2)
    rho = np.degrees(np.arctan2(np.hypot(k[:, 0], k[:, 1]), k[:, 2]))
    sigma = np.degrees(np.unwrap(np.arctan2(k[:, 1], k[:, 0])))
    track.plot(sigma, rho, color="C0")
    track.scatter(sigma[0], rho[0], color="C2", s=30, label="start")
    track.scatter(sigma[-1], rho[-1], color="C3", s=30, label="end")
    track.invert_yaxis()
    track.set_xlabel(r"azimuth $\sigma$ (deg)")
    track.set_ylabel(r"polar distance $\rho$ from the Earth's axis (deg)")
    track.grid(True, alpha=0.4)
    track.legend(fontsize="small")
    track.set_title("Track of the axis tip")

    ax2 = fig.add_subplot(1, 3, 3)
    ax2.plot(time / DAY, drift_angle * RAD_TO_ARCSEC, color="C0")
    ax2.set_xlabel("time (days)")
    ax2.set_ylabel("angle from the initial axis (arcsec)")
    ax2.grid(True, alpha=0.4)
    ax2.set_title("Drift angle")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
