"""The lock files (requirements/): complete, CPU-only torch, and a serving lock without the offline extras."""

from __future__ import annotations

import re
import tomllib

import pytest

from tests.deploy.contract import REPO

SERVE, ALL = REPO / "requirements" / "serve.txt", REPO / "requirements" / "all.txt"
# torch 2.13.0+cpu's own requirements (its METADATA); the CUDA build adds nvidia-* and triton.
TORCH_CPU_REQUIRES = {"filelock", "typing-extensions", "setuptools", "sympy", "networkx", "jinja2", "fsspec"}
OFFLINE_ONLY = {"ray", "casadi", "matplotlib", "tqdm", "pytest", "hypothesis"}


def pins(path) -> dict[str, str]:
    out = {}
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            m = re.fullmatch(r"([A-Za-z0-9_.\-]+)==(\S+)", line)
            assert m, f"{path.name}: not an exact pin: {line!r}"
            out[m.group(1).lower().replace("_", "-")] = m.group(2)
    return out


def _name(req: str) -> str:
    return re.split(r"[\s\[<>=!~;]", req, maxsplit=1)[0].lower().replace("_", "-")


@pytest.fixture(scope="module")
def project() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())["project"]


@pytest.mark.parametrize("path", [SERVE, ALL], ids=["serve", "all"])
def test_torch_is_the_cpu_build_with_its_requirements(path):
    p = pins(path)
    assert p["torch"] == "2.13.0+cpu"
    assert TORCH_CPU_REQUIRES <= set(p), f"missing: {TORCH_CPU_REQUIRES - set(p)}"
    assert not [n for n in p if n.startswith("nvidia-") or n == "triton"], "a CUDA torch's dependencies"


def test_serve_lock_has_the_dependencies_and_postgres_only(project):
    p = pins(SERVE)
    wanted = {_name(r) for r in project["dependencies"]} | {"psycopg", "psycopg-binary"}
    assert wanted <= set(p), f"missing: {wanted - set(p)}"
    assert not OFFLINE_ONLY & set(p), f"offline-only packages in the serving lock: {OFFLINE_ONLY & set(p)}"


def test_all_lock_has_every_extra_at_the_serve_versions(project):
    p, serve = pins(ALL), pins(SERVE)
    extras = {_name(r) for reqs in project["optional-dependencies"].values() for r in reqs}
    assert extras <= set(p), f"missing: {extras - set(p)}"
    assert {n: v for n, v in serve.items() if p.get(n) != v} == {}, "the two locks disagree"


def test_pyproject_pins_the_locked_torch(project):
    assert "torch==2.13.0" in project["dependencies"]
