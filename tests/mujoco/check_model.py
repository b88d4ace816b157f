#!/usr/bin/env python3
"""Second opinion on tandem's kinematics and dynamics: MuJoCo 3.17 on the same model file.

Loads follower/model/go2.xml in MuJoCo, evaluates `tandem-follower model` at random states and
compares mass matrix, bias forces, gravity torques, feet, leg Jacobians and centre of mass.
Run by .ci/run as an optional suite: python3 tests/mujoco/check_model.py PATH/TO/tandem-follower
"""
import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
LEGS = ["FL", "FR", "RL", "RR"]
TOLERANCE = 1e-9


def rpy_matrix(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def main(binary):
    model = mujoco.MjModel.from_xml_path(str(ROOT / "follower/model/go2.xml"))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    worst = {}
    for _ in range(25):
        joints = np.array([rng.uniform(-0.5, 0.5), rng.uniform(0.3, 1.2), rng.uniform(-2.3, -1.2)] * 4)
        joints += rng.uniform(-0.1, 0.1, 12)
        rpy = rng.uniform(-0.5, 0.5, 3)
        nu = rng.uniform(-1, 1, 18)
        nu[6:] *= 4
        out = json.loads(subprocess.check_output([
            binary, "model",
            "--joints", ",".join(repr(float(x)) for x in joints),
            "--base-rpy", ",".join(repr(float(x)) for x in rpy),
            "--velocities", ",".join(repr(float(x)) for x in nu),
        ]))
        rot = rpy_matrix(*rpy)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rot.flatten())
        v, w = nu[:3], nu[3:6]
        # MuJoCo's free joint velocity is [v in the world, ω in the body]; tandem's is [v, ω] in B.
        transform = np.eye(18)
        transform[:3, :3] = rot
        data.qpos[:] = 0
        data.qpos[3:7] = quat
        data.qpos[7:] = joints
        data.qvel[:] = transform @ nu
        mujoco.mj_forward(model, data)
        mass = np.zeros((18, 18))
        mujoco.mj_fullM(model, data, mass)
        # ν_mj = T ν: M_t = Tᵀ M T, η_t = Tᵀ (η_mj + M Ṫ ν) with Ṫ ν = [R (ω × v), 0].
        t_dot_nu = np.zeros(18)
        t_dot_nu[:3] = rot @ np.cross(w, v)
        expected_mass = transform.T @ mass @ transform
        expected_bias = transform.T @ (data.qfrc_bias + mass @ t_dot_nu)
        data.qvel[:] = 0
        mujoco.mj_forward(model, data)
        expected_gravity = (transform.T @ data.qfrc_bias)[6:]
        feet, jacobians = [], []
        for i, leg in enumerate(LEGS):
            geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot")
            centre = data.geom_xpos[geom]
            jacp = np.zeros((3, 18))
            mujoco.mj_jac(model, data, jacp, None, centre, model.geom_bodyid[geom])
            feet.append(rot.T @ centre)
            jacobians.append(rot.T @ jacp[:, 6 + 3 * i: 9 + 3 * i])
        com = rot.T @ data.subtree_com[1]
        checks = {
            "mass_matrix": np.abs(np.array(out["mass_matrix"]) - expected_mass).max(),
            "bias": np.abs(np.array(out["bias"]) - expected_bias).max(),
            "joint_gravity_torques": np.abs(np.array(out["joint_gravity_torques"]) - expected_gravity).max(),
            "feet_in_base": np.abs(np.array(out["feet_in_base"]) - np.array(feet)).max(),
            "leg_jacobians_in_base": np.abs(np.array(out["leg_jacobians_in_base"]) - np.array(jacobians)).max(),
            "com_in_base": np.abs(np.array(out["com_in_base"]) - com).max(),
            "total_mass": abs(out["total_mass"] - model.body_mass.sum()),
        }
        for name, err in checks.items():
            worst[name] = max(worst.get(name, 0.0), err)
    for name, err in worst.items():
        print(f"{name:24s} max |tandem - MuJoCo {mujoco.__version__}| = {err:.2e}")
    failed = [n for n, e in worst.items() if not e < TOLERANCE]
    if failed:
        print(f"FAILED: {', '.join(failed)} beyond {TOLERANCE}")
        return 1
    print("ok")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
