"""A minimal rig document around one real gripper (the other devices simulated), for the gripper driver tests."""


def rig_doc(gripper: dict, max_width_mm: float = 110.0, max_gripper_speed_mm_s: float = 400.0) -> dict:
    return {
        "name": "gripper-test", "workspace": {"x_m": [-1, 1], "y_m": [-1, 1], "z_m": [0, 1]},
        "limits": {"max_speed_m_s": 0.2, "max_accel_m_s2": 1.0, "max_grip_force_n": 40.0,
                   "max_gripper_speed_mm_s": max_gripper_speed_mm_s, "max_width_mm": max_width_mm},
        "devices": {"arm": {"driver": "sim"}, "gripper": gripper, "tactile": {"driver": "sim"},
                    "depth": {"driver": "sim"}},
    }
