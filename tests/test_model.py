"""The MJCF: names, parameters, warnings, and the arm read out of it."""

import mujoco
import numpy as np
import pytest

import viapoint
from viapoint.errors import ModelError
from viapoint.physics.arm import MODELS_DIR

NAMED = {
    "body": (mujoco.mjtObj.mjOBJ_BODY, "nbody"),
    "joint": (mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
    "geom": (mujoco.mjtObj.mjOBJ_GEOM, "ngeom"),
    "site": (mujoco.mjtObj.mjOBJ_SITE, "nsite"),
    "actuator": (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu"),
    "tendon": (mujoco.mjtObj.mjOBJ_TENDON, "ntendon"),
    "sensor": (mujoco.mjtObj.mjOBJ_SENSOR, "nsensor"),
    "camera": (mujoco.mjtObj.mjOBJ_CAMERA, "ncam"),
    "light": (mujoco.mjtObj.mjOBJ_LIGHT, "nlight"),
    "key": (mujoco.mjtObj.mjOBJ_KEY, "nkey"),
}


@pytest.mark.parametrize("filename", ["arm.xml", "scene.xml"])
def test_every_element_is_named(filename):
    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / filename))
    for kind, (objtype, count) in NAMED.items():
        start = 1 if kind == "body" else 0  # the world body is unnamed by definition
        for i in range(start, getattr(model, count)):
            assert mujoco.mj_id2name(model, objtype, i), f"{filename}: {kind} {i} has no name"


def test_scene_has_cameras_surface_and_a_720p_buffer():
    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "scene.xml"))
    for cam in ("top", "oblique"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, cam) >= 0
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "surface") >= 0
    assert model.vis.global_.offwidth >= 1280 and model.vis.global_.offheight >= 720


def test_one_second_of_quasi_random_torques_raises_no_warning(arm):
    model = arm.model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    rng = np.random.default_rng(0)
    knots = rng.uniform(-3.0, 3.0, size=(11, 2))  # N m, smoothly interpolated
    steps = int(round(1.0 / model.opt.timestep))
    for k in range(steps):
        s = k / steps * 10
        data.ctrl[:] = knots[int(s)] + (s - int(s)) * (knots[int(s) + 1] - knots[int(s)])
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning), [
        mujoco.mjtWarning(i).name for i, w in enumerate(data.warning) if w.number
    ]
    assert np.isfinite(data.qpos).all() and np.abs(data.qvel).max() > 0.1


def test_options_are_rk4_at_four_milliseconds_without_gravity_contact_or_constraints(arm):
    opt = arm.model.opt
    assert opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert opt.timestep == 0.004
    assert np.all(opt.gravity == 0)
    assert opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONSTRAINT


def test_arm_reads_the_parameter_table_of_models_readme_out_of_the_mjcf(arm):
    np.testing.assert_allclose(arm.lengths, [0.25, 0.35])
    np.testing.assert_allclose(arm.masses, [0.9, 1.1])
    np.testing.assert_allclose(arm.com[:, 0], [0.11, 0.15])
    np.testing.assert_allclose(arm.inertia, [0.065, 0.100])
    np.testing.assert_allclose(arm.damping, [[0.74, 0.10], [0.10, 0.82]], atol=1e-15)
    np.testing.assert_allclose(arm.stiffness, [[10, 4], [4, 8]], atol=1e-15)
    np.testing.assert_allclose(arm.q_rest, arm.home, atol=1e-9)
    np.testing.assert_allclose(arm.home_pen, [0.0, 0.40], atol=1e-9)


def test_pen_site_matches_forward_kinematics(arm):
    data = mujoco.MjData(arm.model)
    rng = np.random.default_rng(1)
    for q in rng.uniform(-np.pi, np.pi, size=(20, 2)):
        data.qpos[:] = q
        mujoco.mj_kinematics(arm.model, data)
        np.testing.assert_allclose(arm.forward_kinematics(q), data.site("pen").xpos[:2], atol=1e-12)


def test_inverse_kinematics_inverts_forward_kinematics_on_the_home_branch(arm):
    rng = np.random.default_rng(2)
    pts = arm.home_pen + rng.uniform(-0.1, 0.1, size=(50, 2))
    q = arm.inverse_kinematics(pts)
    np.testing.assert_allclose(arm.forward_kinematics(q), pts, atol=1e-12)
    assert np.all(np.sign(q[:, 1]) == np.sign(arm.home[1]))


def test_missing_model_file_raises_model_error(tmp_path):
    with pytest.raises(ModelError, match="not found: .*nothere.xml"):
        viapoint.load_arm(tmp_path / "nothere.xml")


def test_model_that_does_not_compile_raises_model_error(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><joint type='nonsense'/></body></worldbody></mujoco>")
    with pytest.raises(ModelError, match="does not compile"):
        viapoint.load_arm(bad)


def test_model_without_pen_site_raises_model_error(tmp_path):
    text = (MODELS_DIR / "arm.xml").read_text().replace('name="pen"', 'name="tip"')
    path = tmp_path / "arm.xml"
    path.write_text(text)
    with pytest.raises(ModelError, match="no site named 'pen'"):
        viapoint.load_arm(path)
