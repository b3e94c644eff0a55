"""Test-only SMPL-family model makers (a plain helper module for tests and benchmarks, not a test file).

``synthetic_model_arrays`` gives the fields of a random but well-formed model file, so that
:class:`htd_refine.body.smpl.SMPLBody` can be tested without the licence-gated files. Tests import it as
``from tests.helpers.smpl_makers import synthetic_model_arrays`` (``tests/`` on ``sys.path``, as for ``selfmade``).
"""
from __future__ import annotations

import numpy as np

from htd_refine.conventions import SMPL_PARENTS


def _family_parents(family: str) -> list[int]:
    parents = list(SMPL_PARENTS[:22])
    if family == "smpl":
        return list(SMPL_PARENTS)
    if family == "smplx":
        parents += [15, 15, 15]  # jaw, left eye, right eye
    for wrist in (20, 21):  # 5 fingers × 3 joints per hand
        for _ in range(5):
            parents += [wrist, len(parents), len(parents) + 1]
    return parents


def synthetic_model_arrays(
    family: str = "smpl",
    num_vertices: int = 200,
    num_shape: int = 10,
    nnz_weights: int = 4,
    joint_support: int = 8,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """A random but well-formed SMPL-family model (the fields of a model file).

    Rows of ``J_regressor`` sum to 1 over ``joint_support`` vertices; each vertex has
    ``nnz_weights`` non-zero skinning weights summing to 1; blend shapes are small.
    SMPL-X gets 300 shape + 100 expression columns when ``num_shape > 300`` is not asked.
    """
    rng = np.random.default_rng(seed)
    parents = _family_parents(family)
    J, V = len(parents), num_vertices
    joints = np.zeros((J, 3))
    for j in range(1, J):
        joints[j] = joints[parents[j]] + rng.normal(0, 0.1, 3)
    # Vertices scattered around an owner joint; as on a real body, a vertex is skinned to
    # its owner and the owner's tree neighbours, and a joint is regressed from nearby vertices.
    owner = rng.integers(0, J, V)
    v = joints[owner] + rng.normal(0, 0.05, (V, 3))
    children = [[c for c in range(J) if parents[c] == j] for j in range(J)]
    weights = np.zeros((V, J))
    for i in range(V):
        j = owner[i]
        near = [x for x in [parents[j]] + children[j] if x >= 0]
        extra = rng.choice(near, size=min(nnz_weights - 1, len(near)), replace=False) if near else []
        js = np.array([j, *extra], dtype=np.int64)
        w = rng.random(len(js)) + 0.05
        w[0] += 1.0  # the owner dominates
        weights[i, js] = w / w.sum()
    jreg = np.zeros((J, V))
    for j in range(J):
        own = np.flatnonzero(owner == j)
        pool = own if len(own) >= min(joint_support, V) else np.arange(V)
        ids = rng.choice(pool, size=min(joint_support, len(pool)), replace=False)
        w = rng.random(len(ids)) + 0.1
        jreg[j, ids] = w / w.sum()
    S = num_shape + (100 if family == "smplx" and num_shape == 300 else 0)
    f = rng.integers(0, V, (max(1, 2 * V), 3))
    return {
        "owner": owner,  # not a model field: the joint each vertex was placed around
        "v_template": v,
        "shapedirs": rng.normal(0, 0.01, (V, 3, S)),
        "posedirs": rng.normal(0, 0.002, (V, 3, (J - 1) * 9)),
        "J_regressor": jreg,
        "weights": weights,
        "kintree_table": np.stack([np.array([2**32 - 1] + parents[1:], np.int64), np.arange(J)]).astype(np.uint32),
        "f": f.astype(np.uint32),
    }
