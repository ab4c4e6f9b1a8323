import numpy as np
import pytest

from service.learning.dataset import run_episode
from service.learning.parallel import LocalExecutor, make_executor
from tests.learning.conftest import TINY

JOBS = [(TINY.__class__(**(TINY.__dict__ | {"steps": 3})), s) for s in (0, 1)]


def _same(a, b):
    return all(np.array_equal(a[k], b[k]) for k in ("full", "reduced", "labels", "status"))


@pytest.fixture(scope="module")
def serial():
    return dict(LocalExecutor(1).run(run_episode, JOBS))


def test_process_pool_gives_the_serial_records(serial):
    pooled = dict(LocalExecutor(2).run(run_episode, JOBS))
    assert sorted(pooled) == [0, 1] and all(_same(pooled[i], serial[i]) for i in pooled)


def test_ray_backend_gives_the_process_pool_records(serial):
    pytest.importorskip("ray", reason="ray is not installed (pip install '.[ray]')")
    ex = make_executor("ray", workers=2)
    try:
        got = dict(ex.run(run_episode, JOBS))
    finally:
        ex.ray.shutdown()
    assert sorted(got) == [0, 1] and all(_same(got[i], serial[i]) for i in got)


def test_unknown_backend_is_refused():
    with pytest.raises(ValueError, match="backend"):
        make_executor("dask")
