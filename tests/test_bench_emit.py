"""bench/_emit.py: the output tail of bench/parity.py and bench/soak.py."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench"
sys.path.insert(0, str(BENCH))
import _emit  # noqa: E402

sys.path.remove(str(BENCH))


def test_emit_prints_and_writes_both_files(tmp_path, capsys):
    summary = {"ok": True, "frames": [1, 2], "name": "x"}
    md = "| a | b |\n|---|---|\n| 1 | 2 |\n"
    _emit.emit(summary, md, json_path=str(tmp_path / "s.json"), md_path=str(tmp_path / "s.md"))
    assert capsys.readouterr().out == md + "\n"
    assert json.loads((tmp_path / "s.json").read_text()) == summary
    assert (tmp_path / "s.md").read_text() == md


def test_emit_without_paths_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _emit.emit({"ok": False}, "text")
    assert capsys.readouterr().out == "text\n"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("script", ["parity.py", "soak.py"])
def test_scripts_take_the_output_options(script):
    out = subprocess.run([sys.executable, str(BENCH / script), "--help"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "--json JSON" in out.stdout and "--md MD" in out.stdout
