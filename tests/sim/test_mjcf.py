import sim  # noqa: F401
from sim.homes import generate_home
from sim.mjcf import PARKED_Z, compile_home, home_spec

import mujoco
import numpy as np


def test_same_seed_same_compiled_model():
    a, b = home_spec(generate_home(9)).to_xml(), home_spec(generate_home(9)).to_xml()
    assert a == b


def test_names_and_mocap_objects():
    home = generate_home(4)
    model = compile_home(home)
    for rec in home.receptacles:
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"rec/{rec.index}_{rec.cls}") >= 0
    for obj in home.objects:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"obj/{obj.cls}")
        assert body >= 0 and model.body_mocapid[body] >= 0
    assert model.nmocap == len(home.objects)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert (data.mocap_pos[:, 2] <= PARKED_Z).all()
    assert all(model.light_castshadow == 0)


def test_furniture_geoms_stay_inside_their_boxes():
    home = generate_home(12)
    model = compile_home(home)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for rec in home.receptacles:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"rec/{rec.index}_{rec.cls}")
        lo = np.array(rec.box[:3]) - np.array(rec.box[3:]) / 2 - 1e-6
        hi = np.array(rec.box[:3]) + np.array(rec.box[3:]) / 2 + 1e-6
        for g in np.nonzero(model.geom_bodyid == body)[0]:
            half = np.abs(data.geom_xmat[g].reshape(3, 3)) @ model.geom_size[g]
            assert (data.geom_xpos[g] - half >= lo).all() and (data.geom_xpos[g] + half <= hi).all(), (rec.cls, g)


def test_objects_at_given_boxes():
    home = generate_home(4)
    boxes = np.zeros((len(home.objects), 6))
    boxes[:, :3] = [2.0, 2.0, 0.8]
    boxes[:, 3:] = 0.1
    model = compile_home(home, boxes)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert np.allclose(data.mocap_pos, boxes[:, :3])
