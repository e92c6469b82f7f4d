"""Plots of simulation results (matplotlib, written to files)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from ngfmu.fmu.variables import AXIS, PREDICTION
from ngfmu.units import DAY, RAD_TO_ARCSEC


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


def plot_system_axes(result: np.ndarray, path: str | Path, title: str) -> Path:
    """True and predicted axis on the unit sphere and their (sigma, rho) tracks."""
    k = np.column_stack([result[n] for n in AXIS])
    k_hat = np.column_stack([result[n] for n in PREDICTION])
    fig = plt.figure(figsize=(12, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    u, v = np.mgrid[0 : 2 * np.pi : 37j, 0 : np.pi : 19j]
    ax.plot_wireframe(np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v),
                      color="0.85", linewidth=0.5)
    ax.plot(*k.T, color="C0", linewidth=1.4, label="true axis k (NGDrift)")
    ax.plot(*k_hat.T, color="C1", linewidth=1.0, linestyle="--",
            label="predicted axis k_hat (NGCompensator)")
    ax.scatter(*k[0], color="C2", s=30, label="start")
    ax.set_xlabel(r"$\xi_1$")
    ax.set_ylabel(r"$\xi_2$")
    ax.set_zlabel(r"$\xi_3$ (Earth's axis)")
    ax.set_box_aspect((1, 1, 1))
    ax.legend(loc="upper left", fontsize="small")
    ax.set_title("Axis on the unit sphere (inertial frame)")
    track = fig.add_subplot(1, 2, 2)
    for vec, style, label in ((k, "-", "true k"), (k_hat, "--", "predicted k_hat")):
        rho = np.degrees(np.arctan2(np.hypot(vec[:, 0], vec[:, 1]), vec[:, 2]))
        sigma = np.degrees(np.unwrap(np.arctan2(vec[:, 1], vec[:, 0])))
        track.plot(sigma, rho, linestyle=style, label=label)
    track.invert_yaxis()
    track.set_xlabel(r"azimuth $\sigma$ (deg)")
    track.set_ylabel(r"polar distance $\rho$ from the Earth's axis (deg)")
    track.grid(True, alpha=0.4)
    track.legend(fontsize="small")
    track.set_title("Track of the axis tip")
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_system_residual(result: np.ndarray, path: str | Path, title: str) -> Path:
    """The residual (arcsec) against time (days)."""
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(result["time"] / DAY, result["residual"] * RAD_TO_ARCSEC, color="C3")
    ax.set_xlabel("time (days)")
    ax.set_ylabel("residual angle(k, k_hat) (arcsec)")
    ax.grid(True, alpha=0.4)
    ax.set_title(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
