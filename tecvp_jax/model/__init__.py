"""The robot and its world: constants of the hexapod (``robot``, start here), leg kinematics in frame H
(``kinematics``), slopes as model data (``terrain``) and the MJCF beside them (``mjcf/hexapod.xml``).

Lowest layer: imports nothing of this package but ``_xla``."""
