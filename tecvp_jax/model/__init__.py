"""The robot and its world: constants of the hexapod (``robot``, start here), leg kinematics in frame H
(``kinematics``), slopes as model data (``terrain``) and the MJCF beside them (``mjcf/hexapod.xml``). A robot file
(``schema: tecvp-robot/1``) as typed models (``robot_file``), the designer's checks and refusals computed from
its numbers (``checks``) and its MuJoCo model built with MjSpec (``build``); ``docs/robot.md``.

Lowest layer: imports nothing of this package but ``_xla`` and ``_fields``."""
