"""Where the source revision of the manifest and of resched_build_info comes from."""

import importlib.util
import shutil
import subprocess
from pathlib import Path

from service import revision
from service.revision import ENV, source_revision


def test_the_environment_names_the_revision_of_a_copied_tree(monkeypatch):
    monkeypatch.setenv(ENV, " 0123abc ")
    assert source_revision() == "0123abc"


def test_a_checkout_gives_its_head_and_a_tree_outside_git_none(monkeypatch, tmp_path):
    monkeypatch.delenv(ENV, raising=False)
    here = Path(revision.__file__).parent
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True)
    assert source_revision() == (head.stdout.strip() if head.returncode == 0 else None)
    copy = tmp_path / "revision.py"  # tmp_path lies outside any git checkout
    shutil.copy(revision.__file__, copy)
    spec = importlib.util.spec_from_file_location("copied_revision", copy)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.source_revision() is None
