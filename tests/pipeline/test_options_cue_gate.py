"""Issue 27: ``refine --cue-gate`` reaches the cue options (default calibrated) and a bad value is refused (fast)."""
from __future__ import annotations

import argparse

import pytest

from htd_refine.commands.refine import add_arguments
from htd_refine.pipeline.options import options_from_cli


def _parse(*argv):
    p = argparse.ArgumentParser()
    add_arguments(p)
    return vars(p.parse_args(["in.npz", "-o", "out.npz", *argv]))


def test_cue_gate_default_and_passed_through():
    assert options_from_cli(_parse()).cues.gate == "calibrated"
    assert options_from_cli(_parse("--cue-gate", "camera")).cues.gate == "camera"
    assert options_from_cli(_parse("--cue-gate", "off")).cues.gate == "off"
    assert options_from_cli(_parse("--cue-gate", "full-share")).cues.gate == "full-share"
    assert options_from_cli(_parse("--cue-gate", "calibrated")).cues.gate == "calibrated"
    assert options_from_cli({}).cues.gate == "calibrated"  # a batch item without the key: the default too
    with pytest.raises(SystemExit):
        _parse("--cue-gate", "sometimes")


def test_predict_cues_refuses_an_unknown_gate_before_any_work():
    import numpy as np

    from htd_refine.cues.predict import GATES, predict_cues
    from tests.helpers.walks import shaky_walk

    assert GATES == ("off", "camera", "full-share", "adaptive", "consistent", "calibrated", "all")
    seq = shaky_walk(T=40)
    seq = seq.replace(kp2d=np.zeros((40, 17, 2), np.float32), kp2d_conf=np.ones((40, 17), np.float32))
    with pytest.raises(ValueError, match="gate must be one of"):
        predict_cues(seq, model_path="no-such-model.pt", gate="sometimes")  # refused before the model is read
