import shutil

import pytest

from tests.deploy.contract import REPO


@pytest.fixture(scope="session")
def promtool() -> str:
    exe = shutil.which("promtool")
    if exe is None:
        pytest.skip("promtool not installed (Debian package `prometheus`; .ci/system-deps.sh installs it)")
    return exe


@pytest.fixture(scope="session")
def docker_compose() -> list[str]:
    exe = shutil.which("docker-compose")
    if exe is None:
        pytest.skip("docker-compose not installed (Debian package `docker-compose`; .ci/system-deps.sh installs it)")
    return [exe, "--project-directory", str(REPO), "-f", str(REPO / "docker-compose.yml")]
