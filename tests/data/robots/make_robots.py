"""The committed robots of the design space (tests/test_design_space.py): each a ``tecvp_jax.testing.Design``
built into a robot file by ``design_robot``, spanning ``DESIGN_RANGES``. Regenerate every file, from the
repository root:

    PYTHONPATH=. python tests/data/robots/make_robots.py

``EXPECTED`` says what ``tecvp robot`` does with each: ``"accepted"`` (every flat-ground plan feasible), or the
start of its one-line refusal.
"""

from __future__ import annotations

import os
import sys

from tecvp_jax.testing import Design, design_file_text

HERE = os.path.dirname(os.path.abspath(__file__))
COMMAND = "`PYTHONPATH=. python tests/data/robots/make_robots.py`"
SCHEMA_PATH = "../../../configs/tecvp-robot.schema.json"

# name: (why it is here, its Design)
DESIGNS = {
    "long_shank_paper_thigh": ("A shank half as long again as the thigh on narrow hips, its thigh at the paper "
                               "robot's wheeled angle: its rear knee wheels cannot follow the recipe's 12 deg one-sided slope.",
                   Design("long_shank_paper_thigh", leg_m=0.62, total_mass_kg=33.0, shank_over_thigh=1.5, l0_over_leg=0.15,
                          end_hip_x_over_leg=0.75, side_hip_y_over_leg=0.32, side_hip_x_over_end=0.55,
                          torso_mass_fraction=0.65, torso_com_x_over_length=0.0, torso_com_y_over_length=0.0,
                          knee_wheel_over_shank=0.25, motor_over_tripod_torque=3.0, stance_reach=0.7,
                          control_period_s=0.001)),
    "short_shank_wide": ("A shank shorter than the thigh on wide hips (issue 44's second robot).",
                         Design("short_shank_wide", leg_m=0.6, total_mass_kg=43.0, shank_over_thigh=0.65,
                                l0_over_leg=0.2, end_hip_x_over_leg=0.8, side_hip_y_over_leg=0.85,
                                side_hip_x_over_end=0.55, torso_mass_fraction=0.65, torso_com_x_over_length=0.0,
                                torso_com_y_over_length=0.0, knee_wheel_over_shank=0.28,
                                motor_over_tripod_torque=4.5, stance_reach=0.7, control_period_s=0.001)),
    "period_2ms_paper_thigh": ("A 2 ms control period on a mid-sized robot, its thigh at the paper robot's wheeled "
                               "angle: its rear knee wheels cannot follow the recipe's 12 deg one-sided slope.",
                   Design("period_2ms_paper_thigh", leg_m=0.5, total_mass_kg=30.0, shank_over_thigh=1.1, l0_over_leg=0.18,
                          end_hip_x_over_leg=0.9, side_hip_y_over_leg=0.5, side_hip_x_over_end=0.5,
                          torso_mass_fraction=0.6, torso_com_x_over_length=0.0, torso_com_y_over_length=0.0,
                          knee_wheel_over_shank=0.25, motor_over_tripod_torque=3.5, stance_reach=0.68,
                          control_period_s=0.002)),
    "heavy_off_centre": ("A heavy torso (80 % of the mass) with its CoM 5 % of the body length ahead, 4 % aside.",
                         Design("heavy_off_centre", leg_m=0.7, total_mass_kg=90.0, shank_over_thigh=0.9,
                                l0_over_leg=0.2, end_hip_x_over_leg=0.75, side_hip_y_over_leg=0.45,
                                side_hip_x_over_end=0.55, torso_mass_fraction=0.8, torso_com_x_over_length=0.05,
                                torso_com_y_over_length=-0.04, knee_wheel_over_shank=0.27,
                                motor_over_tripod_torque=2.5, stance_reach=0.72, control_period_s=0.001)),
    "small": ("The smallest and lightest: a 0.3 m leg, 15 kg.",
              Design("small", leg_m=0.3, total_mass_kg=15.0, shank_over_thigh=1.0, l0_over_leg=0.1,
                     end_hip_x_over_leg=1.0, side_hip_y_over_leg=0.6, side_hip_x_over_end=0.5,
                     torso_mass_fraction=0.55, torso_com_x_over_length=0.02, torso_com_y_over_length=0.0,
                     knee_wheel_over_shank=0.3, motor_over_tripod_torque=4.0, stance_reach=0.65,
                     control_period_s=0.001)),
    "large": ("The largest and heaviest: a 1.0 m leg, 120 kg, motors at twice the tripod's need, 2 ms.",
              Design("large", leg_m=1.0, total_mass_kg=120.0, shank_over_thigh=0.8, l0_over_leg=0.12,
                     end_hip_x_over_leg=0.6, side_hip_y_over_leg=0.4, side_hip_x_over_end=0.6,
                     torso_mass_fraction=0.7, torso_com_x_over_length=-0.02, torso_com_y_over_length=0.01,
                     knee_wheel_over_shank=0.2, motor_over_tripod_torque=2.0, stance_reach=0.75,
                     control_period_s=0.002)),
    "large_l0": ("A hip strut of 0.29 of the leg: the end legs' retracted pose folds the foot above the hip joint.",
                 Design("large_l0", leg_m=0.59, total_mass_kg=100.0, shank_over_thigh=1.23, l0_over_leg=0.29,
                        end_hip_x_over_leg=0.8, side_hip_y_over_leg=0.63, side_hip_x_over_end=0.58,
                        torso_mass_fraction=0.74, torso_com_x_over_length=-0.035, torso_com_y_over_length=-0.01,
                        knee_wheel_over_shank=0.33, motor_over_tripod_torque=2.1, stance_reach=0.76,
                        control_period_s=0.002)),
    "big_knee_wheel": ("Knee wheels of 0.35 of a short shank, no hip strut to speak of, long wide hips.",
                       Design("big_knee_wheel", leg_m=0.75, total_mass_kg=43.0, shank_over_thigh=0.64,
                              l0_over_leg=0.005, end_hip_x_over_leg=1.15, side_hip_y_over_leg=0.85,
                              side_hip_x_over_end=0.58, torso_mass_fraction=0.69, torso_com_x_over_length=0.0,
                              torso_com_y_over_length=0.04, knee_wheel_over_shank=0.35,
                              motor_over_tripod_torque=2.0, stance_reach=0.77, control_period_s=0.002)),
    "small_knee_wheel": ("Knee wheels of 0.15 of a long shank, l0 at its 1 mm floor, a light torso, strong motors.",
                         Design("small_knee_wheel", leg_m=0.45, total_mass_kg=25.0, shank_over_thigh=1.3,
                                l0_over_leg=0.0, end_hip_x_over_leg=0.55, side_hip_y_over_leg=0.35,
                                side_hip_x_over_end=0.45, torso_mass_fraction=0.45, torso_com_x_over_length=0.0,
                                torso_com_y_over_length=0.0, knee_wheel_over_shank=0.15,
                                motor_over_tripod_torque=5.0, stance_reach=0.62, control_period_s=0.001)),
    "weak_motors": ("period_2ms with motors 1.01 x the static tripod torque: the stance holds, the tripod gait's "
                    "planned loads do not.",
                    Design("weak_motors", leg_m=0.5, total_mass_kg=30.0, shank_over_thigh=1.1, l0_over_leg=0.18,
                           end_hip_x_over_leg=0.9, side_hip_y_over_leg=0.5, side_hip_x_over_end=0.5,
                           torso_mass_fraction=0.6, torso_com_x_over_length=0.0, torso_com_y_over_length=0.0,
                           knee_wheel_over_shank=0.25, motor_over_tripod_torque=1.01, stance_reach=0.68,
                           control_period_s=0.002)),
    "undersized_motors": ("period_2ms with motors 0.9 x the static tripod torque: they cannot hold the stance.",
                          Design("undersized_motors", leg_m=0.5, total_mass_kg=30.0, shank_over_thigh=1.1,
                                 l0_over_leg=0.18, end_hip_x_over_leg=0.9, side_hip_y_over_leg=0.5,
                                 side_hip_x_over_end=0.5, torso_mass_fraction=0.6, torso_com_x_over_length=0.0,
                                 torso_com_y_over_length=0.0, knee_wheel_over_shank=0.25,
                                 motor_over_tripod_torque=0.9, stance_reach=0.68, control_period_s=0.002)),
}

# the designs with motors outside DESIGN_RANGES are refused, the others accepted
# The robots the mission recipe (`tecvp tune --robot FILE`) is run on (sweeps/mission_<name>): far from the paper's
# proportions, and each designed so that every plan of the recipe (wheeled_slope on each variant up to 12 deg)
# is feasible; `tecvp robot` says the steepest slope each variant's plan takes. Their motors give 4.5 times the
# static tripod torque (the paper robot's knee has 4.2): at 3 times the one command's gains saturated them in the
# switching sequence and on the 12 deg slopes.
DESIGNS.update({
    "long_shank": ("A shank 1.4 times the thigh on narrow hips, its thigh 65 deg from straight down in the "
                           "wheeled stance (the paper's 54.7 leaves the rear knee wheels too little travel for a "
                           "12 deg one-sided slope).",
                           Design("long_shank", leg_m=0.62, total_mass_kg=33.0, shank_over_thigh=1.4,
                                  l0_over_leg=0.15, end_hip_x_over_leg=0.75, side_hip_y_over_leg=0.32,
                                  side_hip_x_over_end=0.55, torso_mass_fraction=0.65, torso_com_x_over_length=0.0,
                                  torso_com_y_over_length=0.0, knee_wheel_over_shank=0.25,
                                  motor_over_tripod_torque=4.5, stance_reach=0.7, control_period_s=0.001,
                                  wheeled_thigh_deg=65.0)),
    "period_2ms": ("A 2 ms control period on a mid-sized robot, its thigh 65 deg from straight down when wheeled.",
                    Design("period_2ms", leg_m=0.5, total_mass_kg=30.0, shank_over_thigh=1.1, l0_over_leg=0.18,
                           end_hip_x_over_leg=0.9, side_hip_y_over_leg=0.5, side_hip_x_over_end=0.5,
                           torso_mass_fraction=0.6, torso_com_x_over_length=0.0, torso_com_y_over_length=0.0,
                           knee_wheel_over_shank=0.25, motor_over_tripod_torque=4.5, stance_reach=0.68,
                           control_period_s=0.002, wheeled_thigh_deg=65.0)),
})
MISSION_ROBOTS = ("long_shank", "short_shank_wide", "period_2ms")

EXPECTED = {name: "accepted" for name in DESIGNS}
EXPECTED["weak_motors"] = "the tripod plan needs "
EXPECTED["undersized_motors"] = "robot.motors.knee_torque_nm: "


def path_of(name: str) -> str:
    """The committed file of design ``name``."""
    return os.path.join(HERE, f"{name}.yaml")


def text_of(name: str) -> str:
    """The file's text as this script writes it."""
    purpose, design = DESIGNS[name]
    return design_file_text(design, COMMAND, purpose, SCHEMA_PATH)


def main() -> int:
    for name in DESIGNS:
        with open(path_of(name), "w", encoding="utf-8") as f:
            f.write(text_of(name))
        print(f"wrote {path_of(name)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
