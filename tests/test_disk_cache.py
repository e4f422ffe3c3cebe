"""Answers kept on disk between runs: keyed by what they depend on, never lost."""

from __future__ import annotations

import json

import pytest

from wristctl.disk_cache import cached_json, quantized


def _keep(value):
    return value


def test_an_answer_is_read_back_by_its_key_and_another_key_computes(tmp_path) -> None:
    calls = []

    def compute():
        calls.append(1)
        return {"x": [1.5, 2.5]}

    doc = {"config": {"a": 1}, "q": quantized([0.1, 0.2], 1e-12)}
    assert cached_json(tmp_path, "t", doc, compute, _keep, _keep, "t") == (
        {"x": [1.5, 2.5]}, False)
    assert cached_json(tmp_path, "t", doc, compute, _keep, _keep, "t") == (
        {"x": [1.5, 2.5]}, True)
    assert len(calls) == 1
    cached_json(tmp_path, "t", {**doc, "config": {"a": 2}}, compute, _keep, _keep, "t")
    assert len(calls) == 2 and len(list(tmp_path.glob("t-*.json"))) == 2


def test_an_entry_its_decoder_refuses_is_computed_again_and_replaced(tmp_path) -> None:
    calls = []

    def compute():
        calls.append(1)
        return 3.0

    def decode(value):
        if not isinstance(value, float):
            raise TypeError(f"not a float: {value!r}")
        return value

    cached_json(tmp_path, "t", {}, compute, _keep, decode, "t")
    (entry,) = tmp_path.glob("t-*.json")
    key = json.loads(entry.read_text())["key"]
    entry.write_text(json.dumps({"key": key, "value": "three"}))
    assert cached_json(tmp_path, "t", {}, compute, _keep, decode, "t") == (3.0, False)
    assert cached_json(tmp_path, "t", {}, compute, _keep, decode, "t") == (3.0, True)
    assert len(calls) == 2


def test_a_folder_that_cannot_be_written_keeps_the_answer_and_says_so_once(
        tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    folder = blocked / "cache"
    for what in ("the first answer", "the second answer"):
        assert cached_json(folder, "t", {"w": what}, lambda: 1.0, _keep, _keep, what) == (
            1.0, False)
    err = capsys.readouterr().err
    assert err.count("cannot cache") == 1
    assert "the first answer" in err and str(folder) in err and "WRISTCTL_CACHE_DIR" in err
    assert list(tmp_path.iterdir()) == [blocked]  # no temporary file left behind


def test_quantized_floats_give_one_key_for_last_bit_noise() -> None:
    assert quantized([0.3, -1e-13], 1e-12) == quantized([0.3 * (1 + 1e-15), -1e-13], 1e-12)
    assert quantized([0.3], 1e-12) != quantized([0.3 + 2e-12], 1e-12)
