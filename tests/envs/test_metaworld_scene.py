import mujoco
import numpy as np
import pytest

from wldm.envs.metaworld_multi import (
    N_TASKS,
    OBS_DIM,
    TASK_JOINTS,
    MetaWorldMultiEnv,
    _metaworld_success,
)
from wldm.envs.metaworld_scene import HAND_HIGH, HAND_LOW, SceneLayout, compose_xml


@pytest.fixture(scope="module")
def env():
    e = MetaWorldMultiEnv("DOBW")
    yield e
    e.close()


def test_scene_is_composed_from_the_installed_metaworld_assets():
    xml = compose_xml()
    assert "metaworld" in xml and "drawer.xml" in xml and "doorlockB.xml" in xml
    assert "buttonbox.xml" in xml and "window_horiz.xml" in xml


def test_scene_compiles_with_all_four_task_joints(env):
    names = [env.model.joint(i).name for i in range(env.model.njnt)]
    for tj in TASK_JOINTS:
        assert tj.joint in names
    obs, info = env.reset(seed=0)
    assert obs.shape == (OBS_DIM,) and np.isfinite(obs).all()
    assert info["task_completed"].dtype == bool and not info["task_completed"].any()


def test_reset_state_has_no_object_contacts(env):
    """At reset no object touches another object (only the arm may touch itself/the table)."""
    env.reset(seed=3)
    m, d = env.model, env.data
    objects = {"drawer", "door", "box", "window"}

    def root_object(body_id):
        while body_id != 0:
            name = m.body(body_id).name
            if name in objects:
                return name
            body_id = m.body_parentid[body_id]
        return None

    for c in d.contact[: d.ncon]:
        a, b = root_object(m.geom_bodyid[c.geom1]), root_object(m.geom_bodyid[c.geom2])
        assert not (a and b and a != b), f"{a} touches {b} at reset"


def test_reset_jitter_is_seeded_and_small(env):
    env.reset(seed=5)
    first = env.model.body_pos.copy()
    env.reset(seed=5)
    assert np.array_equal(first, env.model.body_pos)
    env.reset(seed=6)
    assert not np.array_equal(first, env.model.body_pos)
    for name, nominal in env.layout.nominal().items():
        offset = env.model.body(name).pos - nominal
        assert np.all(np.abs(offset[:2]) <= env.layout.jitter + 1e-12) and offset[2] == 0


def test_success_thresholds_match_metaworld_tests(env):
    """Flags flip exactly where Meta-World's own position-based success test starts to hold."""
    env.reset(seed=0)
    m = env.model
    scratch = mujoco.MjData(m)
    for task, tj in enumerate(TASK_JOINTS):
        thr = env.success_thresholds[task]
        adr = m.joint(tj.joint).qposadr[0]
        direction = np.sign(tj.done_end - tj.initial)
        for q, expected in [(thr - direction * 1e-4, False), (thr + direction * 1e-4, True)]:
            scratch.qpos[:] = env.data.qpos
            scratch.qpos[adr] = q
            mujoco.mj_kinematics(m, scratch)
            assert _metaworld_success(m, scratch, task) == expected
            env.data.qpos[adr] = q
            assert env.task_success()[task] == expected
            env.data.qpos[adr] = tj.initial
    # sanity of the calibrated values (drawer ~1.3 cm from closed, door ~80 deg, button pressed, window 0.19)
    np.testing.assert_allclose(env.success_thresholds, [-0.0129, -1.3827, -0.069, 0.19], atol=2e-3)


def test_each_object_joint_moves_as_its_task_demands(env):
    """Pushing each object the way its task wants moves its joint toward done and trips its flag."""
    for task, tj in enumerate(TASK_JOINTS):
        env.reset(seed=0)
        m, d = env.model, env.data
        adr, dof = m.joint(tj.joint).qposadr[0], m.joint(tj.joint).dofadr[0]
        before = d.qpos[adr]
        for _ in range(400):
            d.qfrc_applied[:] = 0
            d.qfrc_applied[dof] = 20.0 * np.sign(tj.done_end - tj.initial)
            mujoco.mj_step(m, d)
        d.qfrc_applied[:] = 0
        moved = (d.qpos[adr] - before) * np.sign(tj.done_end - tj.initial)
        assert moved > 0.02, f"{tj.joint} did not move toward done"
        assert env.task_success()[task], f"{tj.joint} at {d.qpos[adr]:.3f} is not done"
        others = [t for t in range(N_TASKS) if t != task]
        assert not env.task_success()[others].any(), "moving one object completed another task"


def test_step_latches_first_completion_and_terminates_when_all_done(env):
    obs, info = env.reset(seed=0)
    m, d = env.model, env.data
    # Close the drawer by hand: the flag latches at that step and stays even if reopened.
    d.qpos[m.joint("goal_slidey").qposadr[0]] = 0.0
    obs, reward, terminated, truncated, info = env.step(np.zeros(4))
    assert info["task_completed"].tolist() == [True, False, False, False]
    assert info["task_completion_step"][0] == 1 and reward == 1.0
    d.qpos[m.joint("goal_slidey").qposadr[0]] = -0.15
    obs, reward, terminated, truncated, info = env.step(np.zeros(4))
    assert info["task_completed"][0] and info["task_completion_step"][0] == 1 and not terminated
    for tj, thr in zip(TASK_JOINTS[1:], env.success_thresholds[1:]):
        d.qpos[m.joint(tj.joint).qposadr[0]] = thr + np.sign(tj.done_end - tj.initial) * 0.01
    obs, reward, terminated, truncated, info = env.step(np.zeros(4))
    assert terminated and not truncated and info["task_completed"].all()


def test_truncation_after_budget():
    env = MetaWorldMultiEnv("WBOD", max_episode_steps=5)
    env.reset(seed=0)
    for i in range(5):
        _, _, terminated, truncated, _ = env.step(np.zeros(4))
    assert truncated and not terminated
    env.close()


def test_hand_stays_inside_its_box(env):
    env.reset(seed=0)
    for _ in range(120):
        env.step(np.array([-1.0, 1.0, 1.0, 1.0]))
    mocap = env.data.mocap_pos[0]
    assert np.all(mocap >= HAND_LOW - 1e-9) and np.all(mocap <= HAND_HIGH + 1e-9)


def test_every_handle_is_inside_the_hand_box_under_jitter():
    layout = SceneLayout()
    env = MetaWorldMultiEnv("DOBW", layout=layout)
    for seed in range(10):
        obs, _ = env.reset(seed=seed)
        for task in range(N_TASKS):
            handle = obs[4 + 4 * task : 7 + 4 * task]
            assert np.all(handle[:2] >= HAND_LOW[:2]) and np.all(handle[:2] <= HAND_HIGH[:2])
    env.close()


@pytest.mark.parametrize("tasks", ["DOB", "DOBB", "XOBW", ""])
def test_bad_tasks_raise(tasks):
    with pytest.raises(ValueError):
        MetaWorldMultiEnv(tasks)


def test_gym_registration():
    import gymnasium as gym

    import wldm.envs  # noqa: F401

    env = gym.make("wldm/MetaWorldMulti-v0", tasks="BWDO")
    obs, info = env.reset(seed=0)
    assert obs.shape == (OBS_DIM,)
    assert env.unwrapped.task_ids.tolist() == [2, 3, 0, 1]
    env.close()


def _upright_projection(model, data, camera, point, size):
    """Pixel (row, col) of a world point in an upright ``size``x``size`` image of ``camera``.

    Upright: world-up points to the top of the image.  MuJoCo's raw image follows the
    camera's own y axis; when that axis points down in the world (Meta-World's
    corner cameras), the upright image is the raw one turned by 180 degrees.
    """
    cam = model.camera(camera).id
    R = data.cam_xmat[cam].reshape(3, 3)  # columns: camera x, y, z axes in world
    v = R.T @ (np.asarray(point) - data.cam_xpos[cam])
    f = (size / 2) / np.tan(np.deg2rad(model.cam_fovy[cam]) / 2)
    col = size / 2 + f * v[0] / -v[2]
    row = size / 2 - f * v[1] / -v[2]
    if R[2, 1] < 0:  # camera y axis points down
        row, col = size - row, size - col
    return row, col


def test_rendered_frame_is_upright_and_not_blank():
    env = MetaWorldMultiEnv("DOBW")
    env.reset(seed=0)
    m = env.model
    # Paint the door's safe box pure green so it can be found in the frame.
    door_geoms = [g for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name == "doorlockB"]
    m.geom_matid[door_geoms] = -1
    m.geom_rgba[door_geoms] = (0.0, 1.0, 0.0, 1.0)
    mujoco.mj_forward(m, env.data)
    size = 96
    for camera in ("wldm_front", "corner", "corner2"):
        frame = env.render_frame(camera, size, size)
        assert frame.shape == (size, size, 3) and frame.dtype == np.uint8
        assert frame.std() > 10, "blank frame"
        green = (frame[..., 1] > 150) & (frame[..., 0] < 90) & (frame[..., 2] < 90)
        assert green.sum() > 20, f"{camera}: door box not visible"
        rows, cols = np.nonzero(green)
        row, col = _upright_projection(m, env.data, camera, m.body("door").pos, size)
        assert abs(rows.mean() - row) < 10 and abs(cols.mean() - col) < 10, (
            f"{camera}: door box at ({rows.mean():.0f}, {cols.mean():.0f}), expected ({row:.0f}, {col:.0f})"
        )
    env.close()


def test_object_contacts_detects_objects_touching():
    env = MetaWorldMultiEnv("DOBW")
    env.reset(seed=0)
    assert env.object_contacts() == []
    env.close()
    # A layout that puts the drawer into the door's box: closing the drawer hits it.
    crowded = SceneLayout(drawer=(0.18, 0.88, 0.0), jitter=0.0)
    env = MetaWorldMultiEnv("DOBW", layout=crowded)
    env.reset(seed=0)
    m, d = env.model, env.data
    dof = m.joint("goal_slidey").dofadr[0]
    seen = set()
    for _ in range(300):
        d.qfrc_applied[dof] = 20.0
        mujoco.mj_step(m, d)
        seen.update(env.object_contacts())
    assert (0, 1) in seen
    env.close()
