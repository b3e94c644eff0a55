"""core.cue_gates: the one place the cue gates' names and the default live (every entry point reads them)."""
import inspect

from htd_refine.core.cue_gates import CUE_GATES, DEFAULT_CUE_GATE


def _cue_gate_action(parser, command):
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    return next(a for a in sub._actions if a.dest == "cue_gate")


def test_every_entry_point_defaults_to_the_one_default_gate():
    from htd_refine.bench.runner import BenchConfig
    from htd_refine.cli import build_parser
    from htd_refine.cues.predict import GATES
    from htd_refine.optim.streaming import StreamingRefiner
    from htd_refine.pipeline.options import CueOptions

    assert DEFAULT_CUE_GATE in CUE_GATES and GATES == CUE_GATES
    parser, _ = build_parser()
    for command in ("refine", "bench"):
        action = _cue_gate_action(parser, command)
        assert tuple(action.choices) == CUE_GATES
        # refine's parser keeps None ("not given", so --cue-gate with --cues none is refused:
        # pipeline.seams.check_given); the options read it as the default
        assert action.default == (None if command == "refine" else DEFAULT_CUE_GATE)
    from htd_refine.pipeline.options import options_from_cli

    assert options_from_cli({"cue_gate": None}).cues.gate == DEFAULT_CUE_GATE
    assert CueOptions().gate == DEFAULT_CUE_GATE and BenchConfig().cue_gate == DEFAULT_CUE_GATE
    assert inspect.signature(StreamingRefiner).parameters["cue_gate"].default == DEFAULT_CUE_GATE
