"""What both time-distance diagrams share (the PNG/SVG of a run, and the API's SVG of a stored schedule).

Pure numpy, no plotting library, so the API draws its SVG without matplotlib.
"""

from __future__ import annotations

import numpy as np

from service.network.case import Network

COLOURS = {1: "#9ecae1", 2: "#4292c6", 3: "#08519c", 4: "#08306b"}  # composition (units) -> line colour
HISTORY_COLOUR = "#bbbbbb"  # runs before the decided ones (timetable / history)


def station_positions(network: Network, line: int) -> np.ndarray:
    """Position (km) of each platform's station along the line, ``[P]``: outbound up, inbound back down."""
    ln = network.lines[line]
    S = ln.stations
    pos = np.concatenate([[0.0], np.cumsum(ln.section_length[: S - 1])]) / 1000.0
    return np.concatenate([pos, pos[::-1]])
