"""Time-distance diagram (train graph) of a realised run: one panel per line, trains coloured by units."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from service.network.case import Network, _parse_hhmm  # noqa: E402

COLOURS = {1: "#9ecae1", 2: "#4292c6", 3: "#08519c", 4: "#08306b"}


def station_positions(network: Network, line: int) -> np.ndarray:
    """Position (km) of each platform's station along the line, ``[P]``."""
    ln = network.lines[line]
    S = ln.stations
    pos = np.concatenate([[0.0], np.cumsum(ln.section_length[: S - 1])]) / 1000.0
    return np.concatenate([pos, pos[::-1]])


def train_graph(network: Network, records, windows: list[tuple[int, int]], path: Path, title: str = "") -> Path:
    """Draw realised services ``j`` in ``windows[line] = (first, last)`` (global indices at platform 0).

    ``records`` are the plant's :class:`LineRecord` per line. Writes PNG or SVG by the suffix of ``path``.
    """
    origin = _parse_hhmm(network.timetable.time_origin, "timetable.time_origin")
    fig, axes = plt.subplots(len(network.lines), 1, figsize=(12, 3.2 * len(network.lines)), squeeze=False)
    for m, ln in enumerate(network.lines):
        ax = axes[m, 0]
        rec = records[m]
        x = station_positions(network, m)
        first, last = windows[m]
        for j in range(max(first - int(ln.window_shift[-1]), 0), last + 1):
            t = np.column_stack([rec.arrival[:, j], rec.departure[:, j]]).ravel()
            y = np.repeat(x, 2)
            ok = ~np.isnan(t)
            if ok.sum() < 2:
                continue
            u = int(rec.units[0, j])
            applied = first <= j <= last
            ax.plot((t[ok] + origin) / 3600.0, y[ok], lw=1.4 if applied else 0.6,
                    color=COLOURS.get(u, "k") if applied else "#bbbbbb")
        ax.set_yticks(x[: ln.stations])
        ax.set_yticklabels(ln.station_codes, fontsize=7)
        ax.set_ylabel(f"{ln.code} (km)")
        ax.grid(alpha=0.3)
        ticks = ax.get_xticks()
        ax.set_xticks(ticks)
        ax.set_xticklabels([f"{int(h) % 24:02d}:{int(round((h % 1) * 60)) % 60:02d}" for h in ticks], fontsize=8)
    handles = [plt.Line2D([], [], color=c, lw=2, label=f"{u} units") for u, c in COLOURS.items()]
    handles.append(plt.Line2D([], [], color="#bbbbbb", lw=1, label="before the episode"))
    axes[0, 0].legend(handles=handles, loc="upper right", fontsize=7, ncol=5)
    axes[0, 0].set_title(title)
    axes[-1, 0].set_xlabel("time of day")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
