"""``timed``: a controller's CPU time includes the children it waited for (SCIP solves in a child process)."""

import subprocess
import sys

from service.mpc.episode import timed


def test_timed_counts_a_finished_childs_cpu():
    burn = "import time\nwhile time.process_time() < 0.3: pass"

    @timed
    def control(state):
        subprocess.run([sys.executable, "-c", burn], check=True)
        return None, "child", None

    out = control(None)
    assert out.source == "child" and out.cpu >= 0.25  # the child's 0.3 s, not this process's few ms
