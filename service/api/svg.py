"""Time-distance diagram (train graph) of a stored schedule as a plain SVG string: no plotting library.

One panel per line; x is time of day, y the station position along the line (outbound up the panel, inbound
back down); one polyline per physical train (global service ``j``), coloured by composition; history
services (local ``k`` = 0, 1) grey.
"""

from __future__ import annotations

from html import escape

import numpy as np

from service.mpc.train_graph import COLOURS, HISTORY_COLOUR, station_positions
from service.network.case import Network

W, PANEL, PAD_L, PAD_R, PAD_T, PAD_B = 1100, 260, 70, 20, 30, 30


def diagram(network: Network, response: dict) -> str:
    """The SVG of ``response`` (a stored POST /reschedule body with a schedule)."""
    lines = {d["line"]: d for d in (response.get("schedule") or {}).get("lines", [])}
    origin = network.timetable.origin_s
    H = PAD_T + len(network.lines) * (PANEL + PAD_B)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" '
           'font-family="sans-serif" font-size="10">',
           f'<text x="{PAD_L}" y="18" font-size="13">{escape(network.name)}: schedule {escape(str(response.get("schedule_id")))}'
           f' (s0 = {response.get("s0")}, {escape(str(response.get("provenance", {}).get("source")))})</text>']
    for m, ln in enumerate(network.lines):
        top = PAD_T + m * (PANEL + PAD_B)
        sch = lines.get(ln.code)
        if sch is None:
            continue
        dep, arr = np.asarray(sch["departure"], float), np.asarray(sch["arrival"], float)
        units, first = np.asarray(sch["units"], int), np.asarray(sch["first_service"], int)
        P, N = dep.shape
        t_lo, t_hi = float(np.nanmin(arr)), float(np.nanmax(dep))
        span = max(t_hi - t_lo, 1.0)
        y_pos = station_positions(network, m)
        y_hi = max(float(y_pos.max()), 1e-3)
        X = lambda t: PAD_L + (t - t_lo) / span * (W - PAD_L - PAD_R)  # noqa: E731
        Y = lambda y: top + PANEL - y / y_hi * PANEL  # noqa: E731
        out.append(f'<rect x="{PAD_L}" y="{top}" width="{W - PAD_L - PAD_R}" height="{PANEL}" fill="none" stroke="#ccc"/>')
        for s in range(ln.stations):
            out.append(f'<text x="4" y="{Y(y_pos[s]) + 3:.1f}">{escape(ln.code)} {escape(ln.station_codes[s])}</text>')
        for frac in np.linspace(0, 1, 7):
            t = t_lo + frac * span + origin
            out.append(f'<text x="{X(t_lo + frac * span):.1f}" y="{top + PANEL + 12}" text-anchor="middle">'
                       f'{int(t // 3600) % 24:02d}:{int(t % 3600 // 60):02d}</text>')
        for j in range(int(first.min()), int(first.max()) + N):
            pts, k0 = [], None
            for p in range(P):
                k = j - first[p]
                if 0 <= k < N:
                    k0 = k if k0 is None else k0
                    pts += [f"{X(arr[p, k]):.1f},{Y(y_pos[p]):.1f}", f"{X(dep[p, k]):.1f},{Y(y_pos[p]):.1f}"]
            if len(pts) < 2:
                continue
            k_first = int(j - first[0]) if 0 <= j - first[0] < N else k0
            hist = k_first is not None and k_first < 2
            colour = HISTORY_COLOUR if hist else COLOURS.get(int(units[0, max(0, min(N - 1, j - first[0]))]), "#000")
            out.append(f'<polyline fill="none" stroke="{colour}" stroke-width="{0.8 if hist else 1.4}" '
                       f'points="{" ".join(pts)}"/>')
    for i, (u, c) in enumerate(COLOURS.items()):
        out.append(f'<rect x="{W - 330 + 75 * i}" y="8" width="12" height="8" fill="{c}"/>'
                   f'<text x="{W - 314 + 75 * i}" y="16">{u} units</text>')
    out.append("</svg>")
    return "\n".join(out)
