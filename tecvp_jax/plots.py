"""Plots like the paper's: torso x and z against the reference (Fig. 10), roll and pitch (Fig. 13), wheel
contact forces (Fig. 15, 17, 19). Input: a recorded trajectory (``rollout.StepRecord`` of numpy arrays)."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tecvp_jax import robot  # noqa: E402


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_torso_xz(traj, path, title):
    t = np.asarray(traj.time)
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for ax, i, label in ((axes[0], 0, "x [m]"), (axes[1], 1, "z [m]")):
        ax.plot(t, traj.reference_pose[:, i], color="tab:green", label="desired")
        ax.plot(t, traj.torso_pose[:, i], color="tab:red", label="measured")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend()
    axes[0].set_title(f"{title}: torso CoM (cf. Fig. 10)")
    axes[1].set_xlabel("time [s]")
    _save(fig, path)


def plot_attitude(traj, path, title):
    t = np.asarray(traj.time)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(t, traj.torso_pose[:, 2], label="roll")
    ax.plot(t, traj.torso_pose[:, 3], label="pitch")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("angle [rad]")
    ax.set_title(f"{title}: torso posture (cf. Fig. 13)")
    ax.grid(alpha=0.3)
    ax.legend()
    _save(fig, path)


def plot_contact_forces(traj, path, title):
    t = np.asarray(traj.time)
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    axes[0].plot(t, traj.active_wheel_force, color="k")
    axes[0].set_ylabel("active wheel [N]")
    for i, name in enumerate(robot.LEG_NAMES):
        if robot.HAS_KNEE_WHEEL[i]:
            axes[1].plot(t, traj.knee_wheel_force[:, i], label=name)
        axes[2].plot(t, traj.foot_force[:, i], label=name)
    axes[1].set_ylabel("knee wheels [N]")
    axes[2].set_ylabel("feet [N]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[1].legend(ncol=4, fontsize=8)
    axes[2].legend(ncol=6, fontsize=8)
    axes[0].set_title(f"{title}: contact normal forces (cf. Fig. 15)")
    axes[2].set_xlabel("time [s]")
    _save(fig, path)


def plot_all(traj, out_dir, title):
    paths = {
        "torso_xz": os.path.join(out_dir, "torso_xz.png"),
        "attitude": os.path.join(out_dir, "attitude.png"),
        "contact_forces": os.path.join(out_dir, "contact_forces.png"),
    }
    plot_torso_xz(traj, paths["torso_xz"], title)
    plot_attitude(traj, paths["attitude"], title)
    plot_contact_forces(traj, paths["contact_forces"], title)
    return paths
