"""The command line: tables, JSON output and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from nvslib import cli


def run(*args, env_root=None):
    return subprocess.run([sys.executable, "-m", "nvslib.cli", *args], capture_output=True, text=True, timeout=300)


def test_evaluate_json_last_line(corridor):
    out = run("evaluate", "--dataset", "corridor", "--descriptor", "sad", "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["dataset"] == "corridor" and result["descriptor"] == "sad"
    assert 0.292 <= result["auc"] <= 0.293


def test_evaluate_table(corridor, capsys):
    assert cli.main(["evaluate", "--dataset", "corridor", "--descriptor", "hog"]) == 0
    out = capsys.readouterr().out
    assert "recall@1" in out and "corridor" in out


@pytest.mark.parametrize(
    "args,message",
    [
        (["evaluate", "--dataset", "tokyo", "--descriptor", "sad"], "unknown dataset 'tokyo'"),
        (["evaluate", "--dataset", "corridor", "--descriptor", "vlad"], "unknown descriptor 'vlad'"),
        (["evaluate", "--dataset", "sfu", "--descriptor", "sad", "--no-download", "--root", "/nonexistent"], "not present"),
        (["evaluate", "--dataset", "corridor", "--descriptor", "boq", "--descriptor-option", "backbone=vgg"], "backbone must be one of"),
        (["evaluate", "--dataset", "corridor", "--descriptor", "hog", "--descriptor-option", "cells"], "--descriptor-option takes KEY=VALUE"),
        (["grid", "--dataset", "corridor", "--descriptor", "sad", "--synthesizer-option", "depth"], "--synthesizer-option takes KEY=VALUE"),
    ],
)
def test_user_errors_are_one_line(args, message):
    out = run(*args)
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and message in out.stderr
    assert "Traceback" not in out.stderr


def test_listings(fixture_root, capsys):
    assert cli.main(["datasets", "--root", str(fixture_root)]) == 0
    out = capsys.readouterr().out
    assert out.count("True") == 5
    assert cli.main(["descriptors"]) == 0
    assert "sad" in capsys.readouterr().out


def test_descriptor_options_on_the_command_line(corridor, capsys):
    """``--descriptor-option KEY=VALUE`` (and nvslib 0.2's ``--option``) reaches the descriptor, with Python
    literals read as such: HOG with 32-pixel cells (and blocks) differs from the default."""
    assert cli.main(["evaluate", "--dataset", "corridor", "--descriptor", "hog", "--json"]) == 0
    default = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert cli.main(["evaluate", "--dataset", "corridor", "--descriptor", "hog", "--descriptor-option", "cell=32",
                     "--option", "block=32", "--option", "stride=16", "--json"]) == 0
    coarse = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert coarse["auc"] != default["auc"]
