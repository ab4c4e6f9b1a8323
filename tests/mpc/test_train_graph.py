"""What both diagrams share: station positions along the line, outbound up and inbound back down."""

import numpy as np

from service.mpc.train_graph import COLOURS, station_positions


def test_positions_run_out_and_back(tiny):
    ln = tiny.lines[0]
    x = station_positions(tiny, 0)
    S = ln.stations
    assert x.shape == (ln.platforms,) and x[0] == 0.0
    assert np.all(np.diff(x[:S]) > 0) and np.allclose(x[S:], x[:S][::-1])
    assert x[S - 1] == np.sum(ln.section_length[: S - 1]) / 1000.0


def test_every_composition_has_a_colour(tiny):
    ops = tiny.operations
    assert all(u in COLOURS for u in range(ops.units_min, ops.units_max + 1))
