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


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (figures are files, never windows)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _stride(n: int) -> int:
    return max(1, n // MAX_POINTS)


def figure3(path_stem: Path, columns: dict[str, np.ndarray], estimator: str, members: list[str], T2N: float,
            formats=FORMATS) -> list[Path]:
    """Five panels: reference, the estimator and each of its members."""
    plt = pyplot()
    time = columns["time"]
    step = _stride(len(time))
    fig, axes = plt.subplots(5, 1, figsize=(8, 11), sharex=True)
    for ax, (variable, label) in zip(axes, PANELS):
        scale = 1 / T2N if variable == "T2" else 1.0
        for i, member in enumerate(members):
            key = f"{member}.{variable}"
            if key in columns:
                ax.plot(time[::step], columns[key][::step] * scale, lw=0.8, alpha=0.8, color=member_color(i),
                        label=member.split(".")[-1])
        if f"{estimator}.{variable}" in columns:
            ax.plot(time[::step], columns[f"{estimator}.{variable}"][::step] * scale, lw=1.2, color=FUSED_COLOR,
                    label=estimator)
        if variable in columns and not np.all(np.isnan(columns[variable])):
            ax.plot(time[::step], columns[variable][::step] * scale, lw=1.0, color="k", ls="--", label="reference")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{estimator}: estimates against the reference")
    # fixed margins: tight_layout would draw the figure twice, which is most of its cost
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.05, top=0.95, hspace=0.12)
    return save_figure(fig, path_stem, formats)


def figure4(path_stem: Path, runs: list[tuple[str, np.ndarray, np.ndarray]], T2_true: tuple[np.ndarray, np.ndarray] | None,
            T2N: float, title: str = "Identification of the load time constant", formats=FORMATS,
            fused: str | None = None) -> list[Path]:
    """T2/T2N of several runs (label, time, T2 in s) on one axis; ``fused`` names the label
    drawn in the fused estimate's red (members in their Figure 3 colours)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for label, time, T2 in runs:
        step = _stride(len(time))
        ax.plot(time[::step], T2[::step] / T2N, lw=1.1, label=label, color=label_color(label, fused))
    if T2_true is not None:
        time, T2 = T2_true
        step = _stride(len(time))
        ax.plot(time[::step], T2[::step] / T2N, color="k", ls="--", lw=1.0, label="reference")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("T2 / T2N [-]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.subplots_adjust(left=0.09, right=0.97, bottom=0.12, top=0.92)
    return save_figure(fig, path_stem, formats)


def save_figure(fig, stem: Path, formats=FORMATS) -> list[Path]:
    """Write ``fig`` as ``stem.png`` (and ``stem.pdf`` when asked); returns the paths.

    PNG alone by default: a vector PDF costs as much again to write and is asked for by
    ``outputs.figure_formats: [png, pdf]``.
    """
    plt = pyplot()
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        path = stem.with_suffix(f".{fmt}")
        # PNG: light compression (the files are twice as large, the encoding several times faster)
        fig.savefig(path, dpi=100, pil_kwargs={"compress_level": 1}) if fmt == "png" else fig.savefig(path)
        paths.append(path)
    plt.close(fig)
    return paths
