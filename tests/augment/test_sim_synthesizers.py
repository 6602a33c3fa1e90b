"""The synthesizers against the simulator's ground truth (DESIGN §5 benchmark demos)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from spartn.augment import AugmentParams, augment_demo, make_synthesizer
from spartn.data import load_demos
from spartn.geometry import decode_action
from spartn.sim.collect import collect
from spartn.sim.scene import IK_TOLERANCE_POS, IK_TOLERANCE_ROT, pose_error


@pytest.fixture(scope="module")
def sim_demos(tmp_path_factory):
    path = collect("train", episodes=2, seed=3, out=tmp_path_factory.mktemp("sim") / "demos.hdf5", quiet=True)
    return load_demos(path)


@pytest.fixture(scope="module")
def oracle(sim_demos):
    demos, meta = sim_demos
    synth = make_synthesizer("oracle")
    scene = synth.fit(demos[0], meta.camera, meta.gripper_mask)
    yield synth, scene
    scene.close()


def test_oracle_reproduces_the_recorded_view(sim_demos, oracle):
    demos, meta = sim_demos
    synth, scene = oracle
    d = demos[0]
    T = d.T_world_cam(meta.camera)
    rendered = synth.render(scene, T[[0, 5, 8]])
    keep = ~meta.gripper_mask
    diff = np.abs(rendered.astype(int) - d.images[[0, 5, 8]].astype(int))[:, keep]
    assert diff.mean() <= 1.0  # ≤ 1/255 mean (the scene is static before the gripper closes)


def test_homography_agrees_with_oracle_at_a_pure_rotation(sim_demos, oracle):
    demos, meta = sim_demos
    synth, scene = oracle
    d = demos[0]
    ha = make_synthesizer("homography")
    state = ha.fit(d, meta.camera, meta.gripper_mask)
    k = 6
    T = d.T_world_cam(meta.camera)[k].copy()
    T[:3, :3] = T[:3, :3] @ Rotation.from_euler("xyz", [0.12, -0.1, 0.08]).as_matrix()
    warped = ha.render(state, T[None])[0].astype(int)
    truth = synth.render(scene, T[None])[0].astype(int)
    # Overlap: pixels whose source ray lies inside the original view and outside its gripper region.
    inside = (
        ha.render(
            type(state)(
                images=np.full_like(d.images, 255) * (~meta.gripper_mask)[None, ..., None].astype(np.uint8),
                T_world_cam=state.T_world_cam,
                K=state.K,
            ),
            T[None],
        )[0, ..., 0]
        == 255
    )
    overlap = inside & ~meta.gripper_mask
    assert overlap.mean() > 0.5
    err_ha = np.abs(warped - truth)[overlap].mean()
    err_unwarped = np.abs(d.images[k].astype(int) - truth)[overlap].mean()
    # Resampling floor: the same warp applied to the oracle's own robot-free renders of the source views, so
    # the only error left is bilinear interpolation of this texture at this rotation.
    robot_free = type(state)(images=synth.render(scene, state.T_world_cam), T_world_cam=state.T_world_cam, K=state.K)
    floor = np.abs(ha.render(robot_free, T[None])[0].astype(int) - truth)[overlap].mean()
    assert err_ha < floor + 0.5, (err_ha, floor)  # the warp is right to within interpolation error
    assert err_ha < 0.5 * err_unwarped, (err_ha, err_unwarped)


def test_corrective_action_executed_in_the_simulator_reaches_the_desired_pose(sim_demos, oracle):
    """Alg. 1 line 14 in the real dynamics: from the stored perturbed pose, the stored label lands on the pose
    the expert's action would have reached from the recorded pose."""
    demos, meta = sim_demos
    synth, scene = oracle
    d = demos[0]
    out, _ = augment_demo(
        d,
        meta.camera,
        meta.gripper_mask,
        synth,
        scene,
        AugmentParams(synthesizer="oracle", n_aug=3, seed=1),
        meta.action_scale,
    )
    # Tested where the arm can do what is asked at all: a label the action bounds clipped (the deadline expert's
    # steps reach 4–6 cm, so ε⁻¹ · a can pass ±6 cm on an axis) cannot land on the target, and on GA-DDPG's start
    # poses PyBullet's IK sometimes stops short near a joint limit, at the perturbed pose or at the target even from
    # the recorded pose (the demo itself then missed its own target). Every other sample must land on it.
    def ik_ok(err) -> bool:
        return err[0] < IK_TOLERANCE_POS and err[1] < IK_TOLERANCE_ROT

    tested = 0
    for i in np.flatnonzero(np.all(np.abs(out.actions[:, :6]) < 1.0 - 1e-9, axis=1)):
        k = out.extras["source_step"][i]
        target = d.T_world_ee[k] @ decode_action(d.actions[k], meta.action_scale)[0]
        scene.set_ee_pose(d.T_world_ee[k])
        if not ik_ok(scene.set_ee_pose(target)):
            continue
        scene.set_ee_pose(d.T_world_ee[k])  # as the robot was at step k …
        if not ik_ok(scene.set_ee_pose(out.T_world_ee[i])):  # … then perturbed by ε
            continue
        scene.apply(*decode_action(out.actions[i], meta.action_scale))
        _, T_reached = scene.observe()
        pos_err, rot_err = pose_error(T_reached, target)
        # Two IK solves (to the perturbed pose, then to the target) each within tolerance.
        assert pos_err < 2 * IK_TOLERANCE_POS and rot_err < 2 * IK_TOLERANCE_ROT, (i, k, pos_err, rot_err)
        tested += 1
    assert tested >= len(out) // 3, (tested, len(out))
