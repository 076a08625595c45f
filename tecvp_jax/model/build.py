"""The MuJoCo model of a robot file, built with ``mujoco.MjSpec`` (MuJoCo's model-editing API, no XML templates).

``build_spec(robot)`` returns the spec, ``compile_model(robot)`` the ``MjModel`` (ramp planes marked movable,
as ``robot.load_mj_model`` does), ``mjcf_text(robot)`` the MJCF, every number exact (``spec_xml``), behind a
header comment. ``mjcf/hexapod.xml`` is ``mjcf_text`` of ``configs/robots/paper_hexapod.yaml`` (``tecvp robot
configs/robots/paper_hexapod.yaml --mjcf tecvp_jax/model/mjcf/hexapod.xml``; ``tests/test_robot_file.py`` checks
that it is current and compiles to the builder's model in every field, ``model_differences``), with the same
element names and order: the code finds bodies, joints, geoms, sites and sensors by name and relies on the order
of the legs (``robot.LEG_NAMES``).

What the builder adds beyond the file's numbers (the world and the drawing, the same for every robot):
  - the terrain: the ground plane and three ramp planes, one per lateral group of contact geoms, parked 10 m
    under the ground (``terrain``); the optional heightfield ``rough_ground`` right after them;
  - collision bits: only feet and wheels collide, and only with the terrain (left LF, LR: contype 1|2; centre
    MF, MR, active wheel: 1|4; right RF, RR: 1|8; conaffinity ground 1, ramps 2, 4, 8);
  - contact: friction 1.0 (rubber on rock), condim 3, MuJoCo's default soft-contact parameters;
  - touch sites: the contact sphere grown by ``TOUCH_SITE_MARGIN_M``, so the touch sensors see every contact;
  - the solver effort (``OPTION``): Newton, 3 iterations with 4 line-search iterations, Euler without implicit
    damping, midphase off (reasons in ``docs/robot.md``); the physics step is the file's ``control.period_s``;
  - visual-only capsules for plates, struts and links, a camera, a light, textures (mass 0, never colliding).
Derived lengths are rounded to 1e-12 m (``_tidy``) so that sums of the file's decimals land on the same doubles
as the decimals an MJCF would state (0.55 + 0.03 is 0.5800000000000001, tidied to 0.58).
"""

from __future__ import annotations

import numpy as np

from tecvp_jax.model import layout as robot_lib

LEG_NAMES = robot_lib.LEG_NAMES
TOUCH_SITE_MARGIN_M = 0.006  # touch site radius over its contact sphere's [m]
SIDE_OF_LEG = {"LF": "left", "LR": "left", "MF": "center", "MR": "center", "RF": "right", "RR": "right"}
CONTYPE = {"left": 3, "center": 5, "right": 9}  # 1 (ground) | the bit of that side's ramp
RAMPS = (("ramp_left", 0.55, 0.45, 2), ("ramp_center", 0.0, 0.1, 4), ("ramp_right", -0.55, 0.45, 8))
RAMP_HALF_LENGTH_M, PLANE_GRID_M, PARKED_Z_M = 6.0, 0.05, -10.0
FRICTION = (1.0, 0.005, 0.0001)  # sliding (rubber on rock), torsional, rolling
OPTION = {"solver": "Newton", "iterations": 3, "ls_iterations": 4, "integrator": "Euler"}
TRIPOD_PLATES = (("MF", "LR", "RR"), ("MR", "LF", "RF"))  # plate A (upper), plate B (lower)

# drawing only
VISUAL_RGBA = (0.55, 0.6, 0.68, 1.0)
PLATE_B_RGBA = (0.4, 0.45, 0.55, 1.0)
HUB_RGBA = (0.3, 0.32, 0.36, 1.0)
TOUCH_RGBA = (0.15, 0.15, 0.15, 1.0)
SITE_RGBA = (1.0, 0.3, 0.3, 0.2)
PLATE_EDGE_M, STRUT_RADIUS_M, THIGH_RADIUS_M, SHANK_RADIUS_M, HUB_RADIUS_M = 0.015, 0.03, 0.025, 0.018, 0.2


def _tidy(x):
    """``x`` rounded to 1e-12 (a float or a sequence of them)."""
    if np.ndim(x) == 0:
        return round(float(x), 12) + 0.0
    return [round(float(v), 12) + 0.0 for v in x]


def _defaults(spec, joints):
    import mujoco  # lazy: on tecvp's parser path: MuJoCo after MUJOCO_GL is set (cli.main), --help fast

    main = spec.default
    main.geom.friction = list(FRICTION)
    main.geom.condim = 3
    main.geom.contype = 0
    main.geom.conaffinity = 0
    main.site.type = mujoco.mjtGeom.mjGEOM_SPHERE
    main.site.rgba = list(SITE_RGBA)
    main.site.group = 4
    classes = {}
    visual = classes["visual"] = spec.add_default("visual", main)
    visual.geom.group = 1
    visual.geom.rgba = list(VISUAL_RGBA)
    visual.geom.mass = 0.0
    for side, contype in CONTYPE.items():
        touch = classes[f"touch_{side}"] = spec.add_default(f"touch_{side}", main)
        touch.geom.contype = contype
        touch.geom.rgba = list(TOUCH_RGBA)
    leg = classes["leg_joint"] = spec.add_default("leg_joint", main)
    leg.joint.type = mujoco.mjtJoint.mjJNT_HINGE
    leg.joint.axis = [0.0, 1.0, 0.0]
    leg.joint.armature = joints.leg_armature_kg_m2
    leg.joint.damping = [joints.leg_damping_nm_s_per_rad, 0.0, 0.0]
    leg.joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    wheel = classes["wheel_joint"] = spec.add_default("wheel_joint", main)
    wheel.joint.type = mujoco.mjtJoint.mjJNT_HINGE
    wheel.joint.axis = [0.0, 1.0, 0.0]
    wheel.joint.armature = joints.wheel_armature_kg_m2
    wheel.joint.damping = [joints.wheel_damping_nm_s_per_rad, 0.0, 0.0]
    return classes


def _assets_and_world(spec, heightfield):
    import mujoco  # lazy: on tecvp's parser path: MuJoCo after MUJOCO_GL is set (cli.main), --help fast

    spec.visual.global_.offwidth = 960
    spec.visual.global_.offheight = 540
    if heightfield is not None:
        hx, hy = heightfield["half_size_m"]
        nrow, ncol = heightfield["shape"]
        spec.add_hfield(name=robot_lib.HFIELD_NAME, nrow=nrow, ncol=ncol, userdata=[0.0] * (nrow * ncol),
                        size=[hx, hy, heightfield["max_height_m"], robot_lib.HFIELD_BASE_M])  # flat as compiled
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     width=512, height=512, rgb1=[0.72, 0.62, 0.5], rgb2=[0.66, 0.56, 0.45])
    grid = spec.add_material(name="grid", texrepeat=[1.0, 1.0], texuniform=True, reflectance=0.05)
    grid.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    spec.add_material(name="ramp", rgba=[0.62, 0.45, 0.35, 1.0])
    world = spec.worldbody
    world.add_light(pos=[0.0, 0.0, 4.0], dir=[0.0, 0.0, -1.0], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    plane = mujoco.mjtGeom.mjGEOM_PLANE
    world.add_geom(name="ground", type=plane, size=[0.0, 0.0, PLANE_GRID_M], material="grid", conaffinity=1)
    for name, y, half_width, bit in RAMPS:
        world.add_geom(name=name, type=plane, pos=[0.0, y, PARKED_Z_M], size=[RAMP_HALF_LENGTH_M, half_width,
                       PLANE_GRID_M], material="ramp", conaffinity=bit)
    if heightfield is not None:
        world.add_geom(name=robot_lib.HFIELD_GEOM_NAME, type=mujoco.mjtGeom.mjGEOM_HFIELD,
                       hfieldname=robot_lib.HFIELD_NAME, pos=[heightfield["centre_x_m"], 0.0, 0.0], material="grid",
                       contype=0, conaffinity=1)


def _capsule(body, cls, start, end, radius, rgba=None):
    import mujoco  # lazy: on tecvp's parser path: MuJoCo after MUJOCO_GL is set (cli.main), --help fast

    geom = body.add_geom(default=cls, type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=_tidy([*start, *end]),
                         size=[radius, 0.0, 0.0])
    if rgba is not None:
        geom.rgba = list(rgba)
    return geom


def _site(body, name, radius_m, pos=(0.0, 0.0, 0.0)):
    """A sphere site of ``radius_m`` (its other sizes MuJoCo's defaults, unused by a sphere)."""
    site = body.add_site(name=name, pos=list(pos))
    site.size = [_tidy(radius_m), *site.size[1:]]
    return site


def _leg(spec, torso, classes, r, name, hip_xy):
    import mujoco  # lazy: on tecvp's parser path: MuJoCo after MUJOCO_GL is set (cli.main), --help fast

    legs, sphere = r.legs, mujoco.mjtGeom.mjGEOM_SPHERE
    touch = classes[f"touch_{SIDE_OF_LEG[name]}"]
    hz, l0 = r.hips.z_in_c_m, legs.l0_m
    x, y = hip_xy
    _capsule(torso, classes["visual"], (x, y, hz), (x, y, hz - l0), STRUT_RADIUS_M)
    thigh = torso.add_body(name=f"{name}_thigh", pos=_tidy([x, y, hz - l0]), explicitinertial=True,
                           mass=legs.thigh_mass_kg, ipos=_tidy([0.0, 0.0, -legs.thigh_m / 2]),
                           inertia=list(legs.thigh_inertia_kg_m2))
    thigh.add_joint(name=f"{name}_hip", default=classes["leg_joint"],
                    range=[-np.degrees(r.joints.hip_range_rad), np.degrees(r.joints.hip_range_rad)])
    _capsule(thigh, classes["visual"], (0.0, 0.0, 0.0), (0.0, 0.0, -legs.thigh_m), THIGH_RADIUS_M)
    shank = thigh.add_body(name=f"{name}_shank", pos=[0.0, 0.0, -legs.thigh_m], explicitinertial=True,
                           mass=legs.shank_mass_kg, ipos=_tidy([0.0, 0.0, -legs.shank_m / 2]),
                           inertia=list(legs.shank_inertia_kg_m2))
    shank.add_joint(name=f"{name}_knee", default=classes["leg_joint"],
                    range=[-np.degrees(r.joints.knee_range_rad), np.degrees(r.joints.knee_range_rad)])
    _capsule(shank, classes["visual"], (0.0, 0.0, 0.0), (0.0, 0.0, -(legs.shank_m - legs.foot_radius_m)),
             SHANK_RADIUS_M)
    shank.add_geom(name=f"{name}_foot", default=touch, type=sphere, pos=[0.0, 0.0, -legs.shank_m],
                   size=[legs.foot_radius_m, 0.0, 0.0], mass=0.0)
    _site(shank, f"{name}_foot", legs.foot_radius_m + TOUCH_SITE_MARGIN_M, pos=[0.0, 0.0, -legs.shank_m])
    if name in legs.knee_wheels:
        wheel = thigh.add_body(name=f"{name}_wheel", pos=[0.0, 0.0, -legs.thigh_m])
        wheel.add_joint(name=f"{name}_wheel", default=classes["wheel_joint"])
        wheel.add_geom(name=f"{name}_wheel", default=touch, type=sphere, size=[legs.knee_wheel_radius_m, 0.0, 0.0],
                       mass=legs.knee_wheel_mass_kg)
        _site(wheel, f"{name}_wheel", legs.knee_wheel_radius_m + TOUCH_SITE_MARGIN_M)


def build_spec(r, heightfield: dict | None = None):
    """The ``mujoco.MjSpec`` of a robot file: its bodies, joints, actuators, sensors and the world around them.

    Args:
      r: the checked robot file (``robot_file.RobotFile``).
      heightfield: the rough ground, or None for none: the keyword arguments of ``robot.heightfield_xml`` but
        ``xml`` (``shape`` (nrow, ncol), ``half_size_m`` (hx, hy) [m], ``centre_x_m`` [m], ``max_height_m`` [m]);
        its elevations compile flat (zero) and are set as data at run time.

    Returns:
      The uncompiled spec (physics step ``r.control.period_s`` [s]; joint ranges in degrees, ``compiler.degree``).
    """
    import mujoco  # lazy: on tecvp's parser path: MuJoCo after MUJOCO_GL is set (cli.main), --help fast

    spec = mujoco.MjSpec()
    spec.modelname = "tecvp_hexapod"
    spec.compiler.degree = True  # joint ranges in degrees: the MJCF states them so ("-150 150")
    spec.compiler.autolimits = True
    spec.option.timestep = r.control.period_s
    spec.option.solver = getattr(mujoco.mjtSolver, f"mjSOL_{OPTION['solver'].upper()}")
    spec.option.iterations = OPTION["iterations"]
    spec.option.ls_iterations = OPTION["ls_iterations"]
    spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{OPTION['integrator'].upper()}")
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP) | int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE)
    classes = _defaults(spec, r.joints)
    _assets_and_world(spec, heightfield)

    com = list(r.torso.com_in_c_m)
    hz, aw = r.hips.z_in_c_m, r.active_wheel
    torso = spec.worldbody.add_body(name="torso", pos=_tidy([0.0, 0.0, r.posture.legged_com_height_m - com[2]]),
                                    explicitinertial=True, mass=r.torso.mass_kg, ipos=com,
                                    inertia=list(r.torso.inertia_kg_m2))
    camera = torso.add_camera(name="side", pos=[0.3, -2.6, 0.35], mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM)
    camera.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    camera.alt.xyaxes = [1.0, 0.0, 0.0, 0.0, 0.2, 1.0]
    torso.add_freejoint(name="root")
    _site(torso, "torso_com", 0.02, pos=com)
    hips = r.hips.xy_in_c_m
    for plate, (z, rgba) in enumerate(((hz / 4, None), (hz * 3 / 4, PLATE_B_RGBA))):
        corners = [getattr(hips, n) for n in TRIPOD_PLATES[plate]]
        for k in range(3):
            a, b = corners[k], corners[(k + 1) % 3]
            _capsule(torso, classes["visual"], (a[0], a[1], z), (b[0], b[1], z), PLATE_EDGE_M, rgba)
    hub = torso.add_geom(default=classes["visual"], type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[0.0, 0.0, _tidy(hz / 2)],
                         size=[HUB_RADIUS_M, _tidy(-hz / 2), 0.0])
    hub.rgba = list(HUB_RGBA)
    _capsule(torso, classes["visual"], (0.0, 0.0, hz), (0.0, 0.0, aw.z_in_c_m), STRUT_RADIUS_M)
    wheel = torso.add_body(name="active_wheel", pos=[0.0, 0.0, aw.z_in_c_m])
    wheel.add_joint(name="active_wheel", default=classes["wheel_joint"])
    wheel.add_geom(name="active_wheel", default=classes["touch_center"], type=mujoco.mjtGeom.mjGEOM_SPHERE,
                   size=[aw.radius_m, 0.0, 0.0], mass=aw.mass_kg)
    _site(wheel, "active_wheel", aw.radius_m + TOUCH_SITE_MARGIN_M)
    for name in LEG_NAMES:
        _leg(spec, torso, classes, r, name, getattr(hips, name))

    leg_motor = spec.add_default("leg_motor", spec.default)
    leg_motor.actuator.ctrlrange = [-r.motors.hip_torque_nm, r.motors.hip_torque_nm]
    for name in LEG_NAMES:
        for joint, limit in (("hip", r.motors.hip_torque_nm), ("knee", r.motors.knee_torque_nm)):
            spec.add_actuator(name=f"{name}_{joint}", target=f"{name}_{joint}", default=leg_motor,
                              trntype=mujoco.mjtTrn.mjTRN_JOINT, ctrlrange=[-limit, limit])
    spec.add_actuator(name="active_wheel", target="active_wheel", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                      ctrlrange=[-r.motors.wheel_torque_nm, r.motors.wheel_torque_nm])
    touch = mujoco.mjtSensor.mjSENS_TOUCH
    site = mujoco.mjtObj.mjOBJ_SITE
    for name in LEG_NAMES:
        spec.add_sensor(name=f"{name}_foot", type=touch, objtype=site, objname=f"{name}_foot")
    for name in LEG_NAMES:
        if name in r.legs.knee_wheels:
            spec.add_sensor(name=f"{name}_wheel", type=touch, objtype=site, objname=f"{name}_wheel")
    spec.add_sensor(name="active_wheel", type=touch, objtype=site, objname="active_wheel")
    return spec


def movable_ramps(model):
    """Mark the ramp planes movable: ``geom_sameframe`` cleared, as they are tilted at run time.

    Args:
      model: a compiled ``MjModel`` of this builder (changed in place).

    Returns:
      ``model`` itself.
    """
    import mujoco  # lazy: on tecvp's parser path: MuJoCo after MUJOCO_GL is set (cli.main), --help fast

    for name in robot_lib.RAMP_GEOM_NAMES:
        model.geom_sameframe[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)] = 0
    return model


def compile_model(r, heightfield: dict | None = None):
    """The compiled ``MjModel`` of a robot file, ramps movable (``robot.load_mj_model``'s equal).

    Args:
      r: the checked robot file (``robot_file.RobotFile``).
      heightfield: the rough ground, or None for none: the keyword arguments of ``robot.heightfield_xml`` but
        ``xml`` (``shape`` (nrow, ncol), ``half_size_m`` (hx, hy) [m], ``centre_x_m`` [m], ``max_height_m`` [m]);
        its elevations compile flat (zero) and are set as data at run time.

    Returns:
      ``movable_ramps(build_spec(r, heightfield).compile())``.
    """
    return movable_ramps(build_spec(r, heightfield).compile())


HEADER = """<!--
  Generated from {source} by
    tecvp robot {source} --mjcf {target}
  (tecvp_jax/model/build.py): do not edit; edit the robot file and regenerate.
  Every number is the one the MjSpec builder holds, written exactly (the shortest decimal that reads back as the
  same double) in the notation the builder gave it (joint ranges in degrees, MJCF's default unit; capsules by
  fromto), so this file compiles to the builder's model bit for bit. What each number is and why: the robot
  file's comments and docs/robot.md ("Why the paper robot's numbers", "What the builder adds").
-->
"""


def spec_xml(spec) -> str:
    """The MJCF of ``spec`` as the spec holds it, every number exact.

    ``MjSpec.to_xml`` with the compiler's ``savecompiled`` and ``savecanonical`` off: MuJoCo then writes each
    number's shortest round-trip decimal and keeps ``fromto``, degrees and ``xyaxes`` as written (with them on,
    the default, it writes the compiled values to 6 significant digits, which moves the joint ranges by
    3.9e-6 rad). Neither flag is saved in the XML.

    Args:
      spec: a ``mujoco.MjSpec``; both flags are left off on it.

    Returns:
      The MJCF text.
    """
    spec.compiler.savecompiled = False
    spec.compiler.savecanonical = False
    return spec.to_xml()


def mjcf_text(r, source: str = "ROBOT.yaml", target: str = "OUT.xml") -> str:
    """The MJCF of a robot file (``spec_xml`` of ``build_spec(r)``, no heightfield) behind the ``HEADER`` comment.

    Args:
      r: the checked robot file (``robot_file.RobotFile``).
      source: the robot file's path, as the header names it.
      target: the MJCF's path, as the header's regeneration command names it.

    Returns:
      The MJCF text, checked to compile to ``compile_model(r)`` in every field (``model_differences``).

    Raises:
      ValueError: the MJCF does not compile to the builder's model (names the first field that differs).
    """
    import mujoco  # lazy: on tecvp's parser path: MuJoCo after MUJOCO_GL is set (cli.main), --help fast

    body = spec_xml(build_spec(r))
    differs = model_differences(movable_ramps(mujoco.MjModel.from_xml_string(body)), compile_model(r))
    if differs:
        raise ValueError(f"the MJCF of robot {r.name} does not compile to its MjSpec model: {differs[0]} differs")
    return HEADER.format(source=source, target=target) + body


def model_differences(a, b, skip=()) -> list[str]:
    """Fields of two ``MjModel`` that differ.

    Compared: every array (shape, dtype and values bit for bit, NaNs equal), every size (``n...``), every
    option (``opt.<name>``) and the names (``names``: the name buffer and the body names' addresses).

    Args:
      a, b: the two compiled models.
      skip: field names left out (``"names"``, ``"geom_pos"``, ``"opt.timestep"``, ...).

    Returns:
      The names of the differing fields: ``names`` first, then the model's fields in alphabetical order
      (``dir``), then the options; empty when the models are equal.
    """
    out = []
    if (a.names, a.name_bodyadr.tolist()) != (b.names, b.name_bodyadr.tolist()) and "names" not in skip:
        out.append("names")
    fields = [f for f in dir(a) if not f.startswith("_")]
    for field in fields:
        if field in skip:
            continue
        va, vb = getattr(a, field), getattr(b, field)
        if isinstance(va, np.ndarray):
            if va.shape != vb.shape or va.dtype != vb.dtype or not np.array_equal(va, vb, equal_nan=va.dtype.kind == "f"):
                out.append(field)
        elif isinstance(va, (int, float)) and not isinstance(va, bool) and field.startswith("n"):
            if va != vb:
                out.append(field)
    for field in [f for f in dir(a.opt) if not f.startswith("_") and f"opt.{f}" not in skip]:
        va, vb = getattr(a.opt, field), getattr(b.opt, field)
        if isinstance(va, np.ndarray):
            if not np.array_equal(va, vb):
                out.append(f"opt.{field}")
        elif isinstance(va, (int, float)) and va != vb:
            out.append(f"opt.{field}")
    return out
