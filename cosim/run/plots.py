"""Figures in the style of the paper: Figure 3 (state and parameter transients of one run)
and Figure 4 (T2/T2N transients of several runs on one axis). PNG and PDF."""

from __future__ import annotations

from pathlib import Path

import numpy as np

PANELS = (
    ("w1", "motor speed ω1 [pu]"),
    ("w2", "load speed ω2 [pu]"),
    ("ms", "shaft torque ms [pu]"),
    ("mL", "load torque mL [pu]"),
    ("T2", "load time constant T2/T2N [-]"),
)
MAX_POINTS = 2_000  # per line: about the width of the figure in pixels, more would not show
FORMATS = ("png",)
FUSED_COLOR = "C3"  # the fused estimate, red, in every figure
MEMBER_COLORS = ("C0", "C1", "C2", "C4", "C5", "C6", "C8", "C9")  # members: never the fused red or grey


def member_color(index: int) -> str:
    """The colour of member ``index`` (0-based), the same in Figures 3 and 4."""
    return MEMBER_COLORS[index % len(MEMBER_COLORS)]


def label_color(label: str, fused: str | None = None) -> str | None:
    """Figure 4's colour of a label: the fused estimate's red, a member's colour, else the cycle's."""
    if label == fused:
        return FUSED_COLOR
    suffix = label.rsplit(".", 1)[-1]
    if suffix.startswith("NEKF") and suffix[4:].isdigit():
        return member_color(int(suffix[4:]) - 1)
    return None


PNG_DPI = 135  # 8 in x 135 = 1080 px, the width of report.html's column (70rem less its padding)


def subplots(figsize: tuple[float, float], *args, **kwargs):
    """``(figure, axes)`` like pyplot's ``subplots``, on a bare matplotlib Figure: no pyplot
    state, no interactive backend, and half the import (figures are files, never windows)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*args, **kwargs)


def _stride(n: int) -> int:
    return max(1, n // MAX_POINTS)


SETTLING_FRACTION = 0.05  # the first 5 % of a run (at least 0.5 s) is the filters' start-up transient
SETTLING_MIN_S = 0.5
MARGIN = 0.15  # of the settled span, above and below


def settled_limits(time: np.ndarray, curves: list[np.ndarray], truth: np.ndarray | None = None) -> tuple[float, float] | None:
    """y-limits that show what the curves settle to: the range of every curve after the
    start-up transient (and of the truth, all of it), with a margin.

    A filter started far from the truth swings through tens of T2N in its first 0.1 s;
    limits taken from all the data would show the convergence, the point of the figure, as a
    flat line at the bottom. None when nothing is finite after the transient.
    """
    time = np.asarray(time, dtype=float)
    if not len(time):
        return None
    start = time[0] + max(SETTLING_MIN_S, SETTLING_FRACTION * (time[-1] - time[0]))
    settled = time >= start if np.any(time >= start) else np.ones_like(time, dtype=bool)
    values = [np.asarray(c, dtype=float)[settled] for c in curves]
    if truth is not None:
        values.append(np.asarray(truth, dtype=float))
    finite = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.array([])
    if not finite.size:
        return None
    low, high = float(finite.min()), float(finite.max())
    span = high - low
    # a curve that has settled exactly still gets an axis of ± 5 % of its level
    pad = max(MARGIN * span, 0.05 * max(abs(low), abs(high)), 1e-12)
    return low - pad, high + pad


def show_settled(ax, time: np.ndarray, curves: list[np.ndarray], truth: np.ndarray | None = None) -> None:
    """Set :func:`settled_limits` on ``ax`` and say in its corner what the transient leaves off."""
    limits = settled_limits(time, curves, truth)
    if limits is None:
        return
    ax.set_ylim(*limits)
    everything = np.concatenate([np.asarray(c, dtype=float) for c in curves]) if curves else np.array([])
    everything = everything[np.isfinite(everything)]
    if everything.size and (everything.max() > limits[1] or everything.min() < limits[0]):
        # on a white ground above the curves: the clipped start-up spike runs through this corner
        ax.text(0.01, 0.97, f"start-up off the axis: {everything.min():.3g} … {everything.max():.3g}",
                transform=ax.transAxes, fontsize=7, va="top", color="0.35", zorder=10,
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.9, "pad": 1.5})


def mark_changes(ax, changes, followed=()) -> None:
    """A dotted vertical line at each detected change of the load (s), a dash-dotted one where a
    small change was followed (the covariance of 1/T2 re-opened, T2 then moved by more than its
    band: ``cosim.run.trust.followed_changes``), each kind labelled once."""
    for i, time in enumerate(changes):
        ax.axvline(time, color="0.35", ls=":", lw=1.2, label="change detected" if i == 0 else None)
    for i, time in enumerate(followed):
        ax.axvline(time, color="0.55", ls="-.", lw=1.0, label="small change followed" if i == 0 else None)


def draw_figure3(columns: dict[str, np.ndarray], estimator: str, members: list[str], T2N: float, changes=(),
                 followed=()):
    """Five panels: the true values, the estimator and each of its members (a matplotlib Figure);
    ``changes`` the times (s) of detected changes and ``followed`` of small changes followed,
    marked on the T2 panel."""
    from matplotlib.figure import Figure

    time = columns["time"]
    step = _stride(len(time))
    fig = Figure(figsize=(8, 11))
    axes = fig.subplots(5, 1, sharex=True)
    for ax, (variable, label) in zip(axes, PANELS):
        scale = 1 / T2N if variable == "T2" else 1.0
        curves = []
        for i, member in enumerate(members):
            key = f"{member}.{variable}"
            if key in columns:
                curves.append(columns[key][::step] * scale)
                # each later member drawn thinner over the earlier: where they agree, every one shows
                width = 0.7 + 1.1 * (len(members) - 1 - i) / max(len(members) - 1, 1)
                ax.plot(time[::step], curves[-1], lw=width, alpha=0.8, color=member_color(i),
                        label=member.split(".")[-1])
        if f"{estimator}.{variable}" in columns:
            curves.append(columns[f"{estimator}.{variable}"][::step] * scale)
            ax.plot(time[::step], curves[-1], lw=1.2, color=FUSED_COLOR, label=estimator)
        truth = None
        if variable in columns and not np.all(np.isnan(columns[variable])):
            truth = columns[variable][::step] * scale
            ax.plot(time[::step], truth, lw=1.0, color="k", ls="--", label="true")  # as Figure 4 names it
        show_settled(ax, time[::step], curves, truth)
        if variable == "T2":
            mark_changes(ax, changes, followed)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    # the curves' names in a band of their own under the title: inside a panel they would
    # cover its curves (the speeds run from edge to edge)
    handles, names = axes[0].get_legend_handles_labels()
    columns_per_row = min(len(names), 7) or 1
    rows = -(-len(names) // columns_per_row)
    fig.legend(handles, names, loc="upper center", bbox_to_anchor=(0.54, 0.962), ncol=columns_per_row, fontsize=8,
               frameon=False)
    if changes or followed:  # the T2 panel names what only it draws: the true T2 and the changes
        own = [(h, name) for h, name in zip(*axes[-1].get_legend_handles_labels()) if name not in names]
        axes[-1].legend(*zip(*own), loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{estimator}: estimates against the true values", y=0.99)
    # fixed margins: tight_layout would draw the figure twice, which is most of its cost
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.05, top=0.94 - 0.016 * rows, hspace=0.12)
    return fig


def figure3(path_stem: Path, columns: dict[str, np.ndarray], estimator: str, members: list[str], T2N: float,
            formats=FORMATS, changes=(), followed=()) -> list[Path]:
    """:func:`draw_figure3` written as ``path_stem.png`` (and ``.pdf``)."""
    return save_figure(draw_figure3(columns, estimator, members, T2N, changes, followed), path_stem, formats)


def draw_figure4(runs: list[tuple[str, np.ndarray, np.ndarray]], T2_true: tuple[np.ndarray, np.ndarray] | None,
                 T2N: float, title: str = "Identification of the load time constant", fused: str | None = None,
                 changes=(), followed=()):
    """T2/T2N of several runs (label, time, T2 in s) on one axis, limits from the settled
    part; ``fused`` names the label drawn in the fused estimate's red (members in their
    Figure 3 colours); ``changes`` the times (s) of the fused estimate's detected changes,
    ``followed`` of its small changes followed."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4.5))
    ax = fig.subplots()
    curves, times = [], []
    others = [label for label, _, _ in runs if label != fused]
    for label, time, T2 in runs:
        step = _stride(len(time))
        curves.append(T2[::step] / T2N)
        times.append(time[::step])
        if label == fused:  # on top of its members, as in Figure 3
            width, order = 1.3, 3
        else:  # each later run thinner over the earlier: where they agree, every one shows
            width, order = 0.7 + 1.1 * (len(others) - 1 - others.index(label)) / max(len(others) - 1, 1), 2
        ax.plot(times[-1], curves[-1], lw=width, zorder=order, label=label, color=label_color(label, fused))
    truth = None
    if T2_true is not None:
        time, T2 = T2_true
        step = _stride(len(time))
        truth = T2[::step] / T2N
        ax.plot(time[::step], truth, color="k", ls="--", lw=1.0, label="true")
    if runs and all(len(t) == len(times[0]) and np.array_equal(t, times[0]) for t in times):
        show_settled(ax, times[0], curves, truth)
    elif runs:  # runs of other lengths: the settled part of each
        limits = [settled_limits(t, [c], truth) for t, c in zip(times, curves)]
        limits = [lim for lim in limits if lim is not None]
        if limits:
            ax.set_ylim(min(lo for lo, _ in limits), max(hi for _, hi in limits))
    mark_changes(ax, changes, followed)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("T2 / T2N [-]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.subplots_adjust(left=0.09, right=0.97, bottom=0.12, top=0.92)
    return fig


def figure4(path_stem: Path, runs: list[tuple[str, np.ndarray, np.ndarray]], T2_true: tuple[np.ndarray, np.ndarray] | None,
            T2N: float, title: str = "Identification of the load time constant", formats=FORMATS,
            fused: str | None = None, changes=(), followed=()) -> list[Path]:
    """:func:`draw_figure4` written as ``path_stem.png`` (and ``.pdf``)."""
    return save_figure(draw_figure4(runs, T2_true, T2N, title, fused, changes, followed), path_stem, formats)


def save_figure(fig, stem: Path, formats=FORMATS) -> list[Path]:
    """Write ``fig`` as ``stem.png`` (and ``stem.pdf`` when asked); returns the paths.

    PNG alone by default: a vector PDF costs as much again to write and is asked for by
    ``outputs.figure_formats: [png, pdf]``.
    """
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        path = stem.with_suffix(f".{fmt}")
        # PNG: light compression (the files are twice as large, the encoding several times faster);
        # PNG_DPI makes an 8-inch figure as wide as the report's column, which shows it at full width
        fig.savefig(path, dpi=PNG_DPI, pil_kwargs={"compress_level": 1}) if fmt == "png" else fig.savefig(path)
        paths.append(path)
    return paths
