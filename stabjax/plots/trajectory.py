"""Trajectories: states and controls against time, phases shaded, homogeneous norm on a log axis."""

from __future__ import annotations

import numpy as np

from ..norms import homogeneous_norm
from ._style import new_figure

#: values below this are drawn at it on the log axis (exact zeros included)
NORM_FLOOR = 1e-16
_LINESTYLES = ("-", "--", ":", "-.")


def trajectory_plot(
    trajectories, *, law=None, system=None, weights=None, tol=None, title=None, ic_labels=None, fig=None
):
    """States and controls against time with the phases shaded, and ρ̄(x) on a log axis.

    Args:
        trajectories: a ``stabjax.Trajectory`` (fields ``t (K,)``, ``x (N, K, n)``,
            ``u (N, K, m)``, ``phase (K,)``) or a dict ``{label: Trajectory}`` drawn with one
            line style each (for example the real system and its homogeneous approximation).
            Colour = initial state.
        law: the feedback law; gives the homogeneity weights and the phase names.
        system: the control system; gives the state and control names.
        weights: homogeneity weights r for ρ̄ (default: ``law.settling_weights()``, those of the
            norm ``stabjax.simulate`` settles in, so that ``tol`` is drawn on the same scale).
        tol: a settling tolerance, drawn as a horizontal line on the ρ̄ axis.
        title: figure title.
        ic_labels: one label per initial state for the legend.
        fig: an existing figure (default: a new one).
    """
    if not isinstance(trajectories, dict):
        trajectories = {"": trajectories}
    if not trajectories:
        raise ValueError("trajectory_plot: no trajectories given")
    first = next(iter(trajectories.values()))
    n_ic, _, n_states = np.shape(first.x)
    n_controls = np.shape(first.u)[-1]
    state_names = list(getattr(system, "state_names", [f"x{i + 1}" for i in range(n_states)]))
    control_names = list(getattr(system, "control_names", [f"u{i + 1}" for i in range(n_controls)]))
    if weights is None:
        weights = law.settling_weights() if law is not None else (1.0,) * n_states
    weights = tuple(float(w) for w in weights)
    if len(weights) != n_states:
        raise ValueError(f"trajectory_plot: weights has {len(weights)} entries, the state has {n_states}")
    rows = max(n_states, n_controls + 1)
    fig = fig or new_figure(10.0, 1.7 * rows + 0.8)
    grid = fig.add_gridspec(rows, 2)
    state_axes = [fig.add_subplot(grid[i, 0]) for i in range(n_states)]
    control_axes = [fig.add_subplot(grid[i, 1]) for i in range(n_controls)]
    norm_ax = fig.add_subplot(grid[n_controls:, 1])
    for ax in state_axes[1:] + control_axes + [norm_ax]:
        ax.sharex(state_axes[0])
    colours = [f"C{i % 10}" for i in range(n_ic)]
    for trajectory, style in zip(trajectories.values(), _LINESTYLES * 4, strict=False):
        t = np.asarray(trajectory.t)
        x, u = np.asarray(trajectory.x), np.asarray(trajectory.u)
        rho = np.maximum(homogeneous_norm(weights, x), NORM_FLOOR)
        for k in range(x.shape[0]):
            for i, ax in enumerate(state_axes):
                ax.plot(t, x[k, :, i], style, color=colours[k], lw=1.2)
            for j, ax in enumerate(control_axes):
                ax.plot(t, u[k, :, j], style, color=colours[k], lw=1.2)
            norm_ax.semilogy(t, rho[k], style, color=colours[k], lw=1.2)
    t = np.asarray(first.t)
    phase = np.asarray(first.phase)
    names = _phase_names(law)
    for ax in state_axes + control_axes + [norm_ax]:
        _shade_phases(ax, t, phase)
        ax.grid(alpha=0.3)
    for name, ax in zip(state_names, state_axes, strict=False):
        ax.set_ylabel(f"{name} [1]")
    for name, ax in zip(control_names, control_axes, strict=False):
        ax.set_ylabel(f"{name} [1]")
    r_text = ", ".join(f"{w:.3g}" for w in weights)
    norm_ax.set_ylabel(f"ρ̄(x) = Σ|xᵢ|^(1/rᵢ) [1]\nr = ({r_text})")
    norm_ax.set_ylim(bottom=NORM_FLOOR / 3)
    if tol is not None:
        norm_ax.axhline(tol, color="0.3", lw=0.8, ls="--")
        norm_ax.annotate(
            f"tol = {tol:g}", (t[0], tol), xytext=(2, 2), textcoords="offset points", fontsize="x-small", color="0.3"
        )
    for ax in (state_axes[-1], norm_ax):
        ax.set_xlabel("time t [s]")
    _legend(fig, trajectories, colours, ic_labels, names, phase)
    if title:
        fig.suptitle(title, fontsize="medium")
    return fig


def _phase_names(law):
    if law is None or law.period is None:
        return ("",)
    return ("phase 1: t mod T ∈ [0, T/2]", "phase 2: t mod T ∈ (T/2, T)")


def _shade_phases(ax, t, phase):
    """Grey spans where the law is in its second phase (index 1)."""
    if phase.size == 0 or np.all(phase == phase[0]) and phase[0] == 0:
        return
    second = phase == 1
    padded = np.concatenate([[False], second, [False]]).astype(int)
    changes = np.flatnonzero(np.diff(padded))
    for start, stop in zip(changes[::2], changes[1::2], strict=False):
        left = t[start - 1] if start > 0 else t[start]
        ax.axvspan(left, t[stop - 1], color="0.85", alpha=0.6, lw=0, zorder=0)


def _legend(fig, trajectories, colours, ic_labels, names, phase):
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = []
    if ic_labels is not None:
        handles += [Line2D([], [], color=c, label=str(lab)) for c, lab in zip(colours, ic_labels, strict=False)]
    if len(trajectories) > 1 or next(iter(trajectories)):
        handles += [
            Line2D([], [], color="k", ls=s, label=lab) for lab, s in zip(trajectories, _LINESTYLES * 4, strict=False)
        ]
    if np.any(phase == 1) and len(names) == 2:
        handles += [Patch(facecolor="white", edgecolor="0.6", label=names[0]), Patch(facecolor="0.85", label=names[1])]
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4), fontsize="small")
