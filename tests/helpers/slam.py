"""WA-MPJPE of a refined motion on the SLAM scene (scale tests)."""
from htd_refine.bench.runner import _fk, _gt_dict, _pred
from htd_refine.metrics import evaluate_motion


def _wa(body, gt, scene, seq):
    return evaluate_motion(_pred(*_fk(body, seq), seq), _gt_dict(gt, scene), fps=30.0).metrics["wa_mpjpe"]
