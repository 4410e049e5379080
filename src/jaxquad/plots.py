"""Figures (matplotlib, the optional ``plot`` extra): the one module that imports it.

Every figure is titled, with units, and written atomically (:func:`save`). Flights:
:func:`flight_figure`, :func:`errors_figure`, :func:`paths_figure`; curves:
:func:`panels_figure` (:class:`Panel` axes, optional 3-D paths); a
tuning job's :func:`convergence_figure`; :func:`add_caption` under any of them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


def pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - exercised only without the extra
        raise ImportError("plotting needs matplotlib: pip install 'jaxquad[plot]'") from e
    return plt


def save(fig, path):
    """Write atomically (through jaxquad._io.atomic_write) and close."""
    import io

    from jaxquad._io import atomic_write

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight", metadata={"Software": None})
    atomic_write(path, buf.getvalue())
    pyplot().close(fig)


def paths_3d(ax, flights, show_reference=True):
    """Draw (label, Trajectory) pairs on a 3-D axis; the reference of the first once."""
    if show_reference and flights:
        ref = np.asarray(flights[0][1].reference)
        ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=1.2, label="reference")
    for label, tr in flights:
        p = np.asarray(tr.position)
        ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.2, label=label)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=8)


def errors(axes, flights):
    """Tracking errors x, y, z [m] and heading [rad] vs time on four axes."""
    names = ["x error [m]", "y error [m]", "z error [m]", "heading error [rad]"]
    for label, tr in flights:
        t = np.asarray(tr.t)
        e = np.asarray(tr.error)
        series = [e[:, 0], e[:, 1], e[:, 2], np.asarray(tr.heading_error)]
        for ax, s in zip(axes, series, strict=True):
            ax.plot(t, s, lw=1.0, label=label)
    for ax, n in zip(axes, names, strict=True):
        ax.set_ylabel(n)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    axes[0].legend(fontsize=8)


def flight_figure(flights, title, path):
    """One figure: 3-D reference and flown paths, and tracking errors over time."""
    plt = pyplot()
    fig = plt.figure(figsize=(12, 6))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    paths_3d(ax3, flights)
    axes = [fig.add_subplot(4, 2, 2 * i + 2) for i in range(4)]
    errors(axes, flights)
    fig.suptitle(title)
    save(fig, path)


def errors_figure(flights, title, path, caption=None):
    """Tracking errors x, y, z [m] and heading [rad] of (label, Trajectory) pairs vs time."""
    plt = pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(9, 8.5), sharex=True)
    errors(list(axes), flights)
    fig.suptitle(title)
    _finish(fig, path, caption)


def paths_figure(flights, title, path, caption=None):
    """The 3-D reference and flown paths of (label, Trajectory) pairs."""
    plt = pyplot()
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    paths_3d(ax, flights)
    ax.set_title(title)
    _finish(fig, path, caption)


class Panel(NamedTuple):
    """One 2-D axes of :func:`panels_figure`. ``series``: (label, x, y, style) tuples, a
    fifth item (lower, upper) draws error bars; a label None stays out of the legend.
    ``xlim`` / ``ylim``: (low, high) axis limits (default: matplotlib's); ``equal``: the
    same scale on both axes (a path seen from above)."""

    title: str
    series: list
    xlabel: str
    ylabel: str
    logy: bool = False
    legend_columns: int = 1
    logx: bool = False
    xlim: tuple | None = None
    ylim: tuple | None = None
    equal: bool = False


def draw_panel(ax, panel: Panel) -> None:
    for label, x, y, style, *bars in panel.series:
        if bars:
            ax.errorbar(x, y, yerr=bars[0], fmt=style, capsize=3, label=label)
        else:
            ax.plot(x, y, style, label=label)
    if panel.logy:
        ax.set_yscale("log")
    if panel.logx:
        ax.set_xscale("log")
    if panel.equal:  # with fixed limits the box adapts, else the data limits do
        fixed = panel.xlim is not None or panel.ylim is not None
        ax.set_aspect("equal", adjustable="box" if fixed else "datalim")
    if panel.xlim is not None:
        ax.set_xlim(*panel.xlim)
    if panel.ylim is not None:
        ax.set_ylim(*panel.ylim)
    ax.set_xlabel(panel.xlabel)
    ax.set_ylabel(panel.ylabel)
    ax.set_title(panel.title)
    ax.grid(alpha=0.3, which="both" if panel.logy else "major")
    size = 8 if len(panel.series) <= 4 else 7
    if any(s[0] is not None for s in panel.series):
        ax.legend(fontsize=size, ncol=panel.legend_columns)


def panels_figure(panels, title, path, caption=None, paths=None, size=None, columns=None):
    """:class:`Panel` axes side by side (``columns`` per row, default all in one row),
    then, with ``paths`` = (title, flights), a 3-D axes of flown paths
    (:func:`paths_3d`); ``title`` over all (None: none)."""
    plt = pyplot()
    n = len(panels) + (paths is not None)
    cols = n if columns is None else min(columns, n)
    nrows = -(-n // cols)
    fig = plt.figure(figsize=size or (6.5 * cols, 5.5 * nrows))
    for i, panel in enumerate(panels):
        draw_panel(fig.add_subplot(nrows, cols, i + 1), panel)
    if paths is not None:
        ax = fig.add_subplot(nrows, cols, n, projection="3d")
        paths_3d(ax, paths[1])
        ax.set_title(paths[0])
    if nrows > 1:
        fig.tight_layout(rect=(0, 0, 1, 0.96 if title else 1))
    if title:
        fig.suptitle(title)
    _finish(fig, path, caption)


def convergence_figure(
    history, refine, path, title, ylabel, reference=None, caption=None, search="GA"
):
    """A tuning job's convergence: the search's (``search``: "GA" or "CMA-ES") best /
    median / best-so-far per generation (rows of ``history.csv``), then the refinement
    steps (rows of ``refine.csv``), log scale. ``reference``: (label, J) drawn as a
    horizontal line; ``caption`` under the axes."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5))
    gens = [r["generation"] for r in history]
    ax.plot(gens, [r["best"] for r in history], "o-", ms=3, label=f"{search}: best of generation")
    ax.plot(
        gens, [r["median"] for r in history], "s--", ms=3, label=f"{search}: median of generation"
    )
    ax.plot(gens, [r["best_so_far"] for r in history], "k-", label=f"{search}: best so far")
    if refine:
        steps = [len(gens) + r["step"] + 1 for r in refine]
        ax.plot(steps, [r["objective"] for r in refine], "r.-", label="refinement (Adam)")
    if reference is not None:
        ax.axhline(reference[1], color="gray", ls=":", label=reference[0])
    ax.set_yscale("log")
    ax.set_xlabel(f"{search} generation, then gradient-refinement step")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _finish(fig, path, caption)


def envelope_figure(reports, path, caption=None):
    """Heatmaps of :func:`jaxquad.envelope.envelope` reports: per report (``reports``:
    (title, report) pairs, one row each) and law, path x wind speed coloured by the
    fraction of flights diverged, annotated with the median ISE [m^2] of those that flew;
    a vertical bar marks each path's ``limit_diverged``."""
    plt = pyplot()
    laws = sorted({c["law"] for _, r in reports for c in r["cells"]})
    speeds = [r["wind_speeds"] for _, r in reports]
    width = max(len(s) for s in speeds)
    height = max(len({c["path"] for c in r["cells"]}) for _, r in reports)
    fig, axes = plt.subplots(
        len(reports), len(laws), squeeze=False, layout="constrained",
        figsize=(max(6.0, 0.45 * width + 2) * len(laws), (0.55 * height + 1.8) * len(reports)),
    )  # fmt: skip
    image = None
    for i, (title, report) in enumerate(reports):
        ws = report["wind_speeds"]
        for j, law in enumerate(laws):
            ax = axes[i][j]
            cells = [c for c in report["cells"] if c["law"] == law]
            frac = np.array([[r["frac_diverged"] for r in c["rows"]] for c in cells])
            image = ax.imshow(frac, cmap="Reds", vmin=0, vmax=1, aspect="auto")
            for y, c in enumerate(cells):
                for x, r in enumerate(c["rows"]):
                    text = "-" if r["ise_median"] is None else f"{r['ise_median']:.2g}"
                    ax.text(x, y, text, ha="center", va="center", fontsize=6,
                            color="white" if r["frac_diverged"] > 0.6 else "black")  # fmt: skip
                if c["limit_diverged"] is not None:
                    k = ws.index(c["limit_diverged"])
                    ax.plot([k + 0.5, k + 0.5], [y - 0.5, y + 0.5], "b-", lw=2)
            ax.set_xticks(range(len(ws)), [f"{w:g}" for w in ws], fontsize=7)
            ax.set_yticks(range(len(cells)), [c["path"] for c in cells])
            ax.set_xlabel("mean wind speed W [m/s]")
            ax.set_title(f"{title}\nlaw {law}", fontsize=9)
    if image is not None:
        fig.colorbar(image, ax=axes, shrink=0.8, label="fraction of flights diverged")
    _finish(fig, path, caption or (
        "Numbers: median ISE [m^2] of the flights that flew. Blue bar: the largest speed "
        "up to which no flight diverged."
    ))  # fmt: skip


def add_caption(fig, text):
    """A wrapped caption under the axes."""
    fig.text(0.01, -0.01, text, wrap=True, ha="left", va="top", fontsize=8)


def _finish(fig, path, caption):
    if caption:
        add_caption(fig, caption)
    save(fig, path)
