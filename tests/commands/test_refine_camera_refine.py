"""`refine --camera-refine auto|on|off` reaches RefineConfig (also through --track all's builder)."""
import pytest

from htd_refine.cli import build_parser
from htd_refine.commands.refine import config_from_args


@pytest.mark.parametrize(
    "flag, want", [([], "auto"), (["--camera-refine", "off"], "off"), (["--camera-refine", "on"], "on")]
)
def test_camera_refine_flag(flag, want):
    parser, _ = build_parser()
    args = parser.parse_args(["refine", "in.npz", "-o", "out.npz", *flag])
    assert config_from_args(args).camera.refine == want


def test_camera_refine_rejects_other_values(capsys):
    parser, _ = build_parser()
    with pytest.raises(SystemExit) as e:
        parser.parse_args(["refine", "in.npz", "-o", "out.npz", "--camera-refine", "maybe"])
    assert e.value.code == 2
