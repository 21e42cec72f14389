"""Atomic output: a file is either its old complete self or the new complete one."""

import json
import os

import numpy as np
import pytest

from robotom import io


def test_atomic_write_replaces_the_file_and_leaves_nothing_else(tmp_path):
    target = tmp_path / "sub" / "report.json"
    io.atomic_write_json(target, {"a": np.float64(1.5), "b": np.arange(3), "c": (1, 2)})
    assert json.loads(target.read_text()) == {"a": 1.5, "b": [0, 1, 2], "c": [1, 2]}
    io.atomic_write_text(target, "new\n")
    assert target.read_text() == "new\n"
    assert os.listdir(target.parent) == ["report.json"]
    mask = os.umask(0)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask  # as open() would make it, not 0600


def test_a_write_that_fails_keeps_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "report.json"
    target.write_text("old")

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(io.os, "replace", broken_replace)
    with pytest.raises(OSError):
        io.atomic_write_text(target, "new")
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["report.json"]


def test_json_refuses_what_it_cannot_write_faithfully(tmp_path):
    with pytest.raises(ValueError):
        io.to_json({"x": float("nan")})
    with pytest.raises(TypeError, match="cannot serialise"):
        io.to_json({"x": object()})
    target = tmp_path / "r.json"
    with pytest.raises(ValueError):
        io.atomic_write_json(target, {"x": float("inf")})
    assert not target.exists()
