"""The robot and its world: the robot as one value (``robot``, start here: ``Robot``, ``paper_robot()``), what every
robot the gaits can use shares (leg names, groups, terrain geom names: ``layout``), leg kinematics in frame H
(``kinematics``), slopes as model data (``terrain``) and the paper robot's files beside them
(``robots/paper_hexapod.yaml``, ``mjcf/hexapod.xml`` generated from it). A robot file (``schema: tecvp-robot/1``)
as typed models (``robot_file``), the designer's checks and refusals computed from its numbers (``checks``) and
its MuJoCo model built with MjSpec (``build``); ``docs/robot.md``.

Lowest layer: imports nothing of this package but ``_xla`` and ``_fields``."""
