"""Plots like the paper's Figs. 4b, 5b and 6b, from ``timeseries.npz`` (PNG and SVG)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

LABELS = (
    "x (m)",
    "y (m)",
    "z (m)",
    "roll (rad)",
    "pitch (rad)",
    "yaw (rad)",
    "arm joint I (rad)",
    "arm joint II (rad)",
    "wrist roll (rad)",
    "gripper (m)",
)


def _boundaries(ax, ts: dict[str, Any]) -> None:
    seg = ts["segment"]
    for k in np.flatnonzero(np.diff(seg)) + 1:
        ax.axvline(ts["t"][k], color="0.75", lw=0.8, zorder=0)


def _save(fig, out: Path, name: str) -> list[Path]:
    paths = []
    for ext in ("png", "svg"):
        p = out / f"{name}.{ext}"
        fig.savefig(p, dpi=110, bbox_inches="tight")
        paths.append(p)
    plt.close(fig)
    return paths


def plot_run(ts: dict[str, Any], out: Path, title: str = "") -> list[Path]:
    """Write ``dof``, ``errors``, ``generators``, ``rotors`` and ``world`` figures into
    ``out`` (the last two where their columns are there: a flight on a rig has neither)."""
    out.mkdir(parents=True, exist_ok=True)
    t = ts["t"]
    paths: list[Path] = []
    ref, st = ts["reference"], ts["state"]
    fig, axes = plt.subplots(5, 2, figsize=(11, 10), sharex=True)
    for k, ax in enumerate(axes.T.ravel()):
        r = ref[:, k]
        s = st[:, k]
        if 3 <= k <= 5:  # angles: unwrap the measurement next to the reference
            s = r + np.remainder(s - r + np.pi, 2 * np.pi) - np.pi
        ax.plot(t, r, color="tab:blue", lw=1.2, label="reference (plan)")
        ax.plot(t, s, color="tab:orange", lw=1.0, ls="--", label="tracked (simulation)")
        _boundaries(ax, ts)
        ax.set_ylabel(LABELS[k])
    axes[0, 0].legend(loc="best", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(f"{title}: the ten VKC degrees of freedom" if title else "VKC degrees of freedom")
    paths += _save(fig, out, "dof")

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(11, 5), sharex=True)
    a1.plot(t, 1000 * ts["position_error"], color="tab:red")
    a1.set_ylabel("position error (mm)")
    a2.plot(t, np.degrees(ts["attitude_error"]), color="tab:purple")
    a2.set_ylabel("attitude error (deg)")
    a2.set_xlabel("time (s)")
    for ax in (a1, a2):
        _boundaries(ax, ts)
    fig.suptitle("tracking errors")
    paths += _save(fig, out, "errors")

    fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    colors = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
    for i in range(ts["thrust_cmd"].shape[1]):
        axes[0].plot(t, ts["thrust_cmd"][:, i], color=colors[i], label=f"generator {i}")
        axes[1].plot(t, ts["alpha_cmd"][:, i], color=colors[i])
        axes[1].plot(t, ts["alpha"][:, i], color=colors[i], ls=":", lw=0.8)
        axes[2].plot(t, ts["beta_cmd"][:, i], color=colors[i])
        axes[2].plot(t, ts["beta"][:, i], color=colors[i], ls=":", lw=0.8)
    axes[0].set_ylabel("thrust T_i (N)")
    axes[1].set_ylabel("tilting alpha_i (rad)")
    axes[2].set_ylabel("twisting beta_i (rad)")
    axes[2].set_xlabel("time (s)  (solid: commanded, dotted: reached)")
    axes[0].legend(loc="best", fontsize=8, ncol=4)
    for ax in axes:
        _boundaries(ax, ts)
    fig.suptitle("thrust generator commands")
    paths += _save(fig, out, "generators")

    if "rotor_thrust" in ts:
        paths += _plot_rotors(ts, out)
    if "interference_loss" in ts:
        paths += _plot_world(ts, out, colors)
    return paths


def _plot_rotors(ts: dict[str, Any], out: Path) -> list[Path]:
    """``rotors``: the 16 rotor thrusts against t_max and the share saturated."""
    t = ts["t"]
    fig, (a1, a2) = plt.subplots(
        2, 1, figsize=(11, 5), sharex=True, gridspec_kw={"height_ratios": [3, 1]}
    )
    a1.plot(t, ts["rotor_thrust"], lw=0.6)
    a1.axhline(2.6, color="k", ls="--", lw=0.8)
    a1.set_ylabel("rotor thrust (N)")
    a2.plot(t, 100 * ts["rotor_saturated"].mean(axis=1), color="tab:red")
    a2.set_ylabel("saturated (%)")
    a2.set_xlabel("time (s)")
    for ax in (a1, a2):
        _boundaries(ax, ts)
    fig.suptitle("rotors (16) and saturation")
    return _save(fig, out, "rotors")


def _plot_world(ts: dict[str, Any], out: Path, colors: list[str]) -> list[Path]:
    """``world``: each generator's share of thrust lost to the others' jets, and, where the
    air moves, the wind at the platform."""
    t = ts["t"]
    wind = ts["wind"]
    windy = bool(np.any(wind))
    fig, axes = plt.subplots(2 if windy else 1, 1, figsize=(11, 6 if windy else 3.5), sharex=True)
    axes = np.atleast_1d(axes)
    for i in range(ts["interference_loss"].shape[1]):
        axes[0].plot(
            t, 100 * ts["interference_loss"][:, i], color=colors[i], label=f"generator {i}"
        )
    axes[0].plot(t, 100 * ts["interference_share"], color="k", lw=1.2, label="all thrust")
    axes[0].set_ylabel("thrust lost to downwash (%)")
    axes[0].legend(loc="best", fontsize=8, ncol=5)
    if windy:
        for k, name in enumerate("xyz"):
            axes[1].plot(t, wind[:, k], lw=0.8, label=f"wind {name}")
        axes[1].plot(t, np.linalg.norm(wind, axis=1), color="k", lw=1.2, label="speed")
        axes[1].set_ylabel("wind (m/s)")
        axes[1].legend(loc="best", fontsize=8, ncol=4)
    axes[-1].set_xlabel("time (s)")
    for ax in axes:
        _boundaries(ax, ts)
    fig.suptitle("the world: downwash interference" + (" and wind" if windy else ""))
    return _save(fig, out, "world")


def load_timeseries(path: Path) -> dict[str, Any]:
    """``timeseries.npz`` as a dict of arrays."""
    with np.load(path) as z:
        return {k: z[k] for k in z.files}
