"""The ``expert`` corrective label rule (issue 17): the scripted expert re-plans at each perturbed pose.

Simulation only, and the upper bound on label quality: offline DART with SPARTN's views. For a sample of step k
perturbed to ``T_world_ee_k @ ε``, the demo's static scene is rebuilt (:meth:`GraspScene.from_scene_attrs`), the arm
is put at the perturbed pose as step k (so the deadline planner sees the steps that are left) and the expert's
action there is the label. The label rules that need no simulator are in :mod:`spartn.augment.labels`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ExpertLabelState:
    scene: object
    expert: object

    def close(self) -> None:
        self.scene.close()


class ExpertLabeler:
    """``fit(demo) -> state``; ``label(state, T_world_ee (n, 4, 4), step) -> (n, 7)`` normalised expert actions."""

    def fit(self, demo) -> ExpertLabelState:
        from spartn.data import DatasetError
        from spartn.sim.benchmarks import make_expert, scene_from_attrs

        if "scene" not in demo.attrs:
            raise DatasetError("<dataset>", demo.name, "attrs/scene", "missing: expert labels need simulator demos")
        scene = scene_from_attrs(demo.attrs["scene"])
        return ExpertLabelState(scene, make_expert(scene.config, "deadline", relabel=True))

    def label(self, state: ExpertLabelState, T_world_ee: np.ndarray, step: int) -> np.ndarray:
        out = []
        for T in np.asarray(T_world_ee, dtype=np.float64).reshape(-1, 4, 4):
            state.scene.teleport(T, int(step))
            state.expert.reset()
            out.append(state.expert.act(state.scene))
        return np.stack(out)


__all__ = ["ExpertLabelState", "ExpertLabeler"]
