"""MJCF model of the planar soft arm, generated from :mod:`softarm_gym.params`.

Discretization (SPEC 1.4, docs/model.md): every segment is ``K`` hinges about z,
spaced ``l = L/K`` apart with the first at ``l/2`` after the segment start,
joined by rigid links. Each hinge has stiffness ``EI / l`` (a beam of length l
bent by a moment M turns by M l / EI) and damping ``beta * EI / l``. One fixed
tendon per segment sums its hinge angles, so its length is the segment's bend
angle ``k L``; the pressure moment is a motor on that tendon, which puts the
same moment on every hinge of the segment and bends it into a uniform arc.
The markers sit mid-way between two hinges (at the segment interfaces), i.e.
on the midpoints of the chain's links, which lie on an arc with the same
tangents as the continuum arc; the fidelity test measures the residual.

Ball transfers (paper Fig. 3): the arm does not collide with the table; the
rolling drag of a ball transfer at every segment end is a pair of
velocity-damping actuators on the marker site (body-frame x and y).

Names (all elements are named): bodies ``base``, ``seg{i}_link{j}``; joints
``seg{i}_hinge{j}``; tendons ``seg{i}_bend``; actuators ``seg{i}_moment`` and
``marker{m}_drag_{x,y}``; sites ``marker{m}`` (m = 0 is the base); sensors
``marker{m}_pos`` and ``seg{i}_bend_angle`` (the tendon length k L, rad); in the scene also ``floor``, ``target`` (mocap body with
site ``target_site``), camera ``top``, light ``top_light``.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import mujoco

from softarm_gym.params import ArmParams, ModelParams

__all__ = [
    "ROBOT_FILE",
    "SCENE_FILE",
    "robot_xml",
    "scene_xml",
    "build_model",
    "assets_dir",
    "write_assets",
]

ROBOT_FILE = "softarm.xml"
SCENE_FILE = "scene.xml"

_SEGMENT_RGBA = ([0.93, 0.55, 0.20, 1.0], [0.98, 0.78, 0.38, 1.0])
_MARKER_RGBA = [0.15, 0.35, 0.95, 1.0]
_MARKER_RADIUS = 0.0105  # visual only: just wider than the 9.5 mm half-height, so it shows from above


def _box_inertia(mass: float, length: float, height: float, thickness: float) -> list[float]:
    """Principal inertia of a box link: x along the backbone, y in-plane height, z thickness."""
    return [
        mass * (height**2 + thickness**2) / 12,
        mass * (length**2 + thickness**2) / 12,
        mass * (length**2 + height**2) / 12,
    ]


def robot_spec(arm: ArmParams | None = None, model: ModelParams | None = None, friction: bool = False) -> mujoco.MjSpec:
    """Build the arm (no scene) as an :class:`mujoco.MjSpec`; ``friction`` adds the
    ball-transfer friction actuators of the rig-grade model (:func:`add_transfer_friction`)."""
    arm = arm or ArmParams()
    model = model or ModelParams()
    K = model.links_per_segment
    link = arm.segment_length / K
    spec = mujoco.MjSpec()
    spec.modelname = "softarm"
    spec.compiler.degree = False
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.option.timestep = model.timestep
    # Euler integrates joint damping implicitly (the stiff, heavily damped short modes);
    # the ball-transfer drag is light (c / m ~ 4 1/s) and is fine explicit.
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT  # ball transfers: drag, no contact

    half_height = arm.section_height / 2
    link_mass = arm.segment_mass / K

    base = spec.worldbody.add_body(name="base")
    base.quat = [math.cos(arm.base_angle / 2), 0, 0, math.sin(arm.base_angle / 2)]  # local x = arm tangent
    base.add_geom(
        name="base_clamp",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.006, 0.025, 0.012],
        pos=[-0.006, 0, 0],
        rgba=[0.3, 0.3, 0.3, 1],
        contype=0,
        conaffinity=0,
    )
    base.add_geom(
        name="base_halflink",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[0, 0, 0, link / 2, 0, 0],
        size=[half_height],
        rgba=_SEGMENT_RGBA[0],
        contype=0,
        conaffinity=0,
    )
    base.add_site(name="marker0", size=[_MARKER_RADIUS], rgba=_MARKER_RGBA)

    parent = base
    offset = link / 2  # distance from the parent body's origin to the next hinge
    for i in range(arm.n_segments):
        stiffness = arm.segment_stiffness(i) / link
        tendon = spec.add_tendon(name=f"seg{i}_bend")
        for j in range(K):
            last = i == arm.n_segments - 1 and j == K - 1
            length = link / 2 if last else link  # the tip link is a half link
            share = length / link  # mass is distributed uniformly along the backbone
            body = parent.add_body(name=f"seg{i}_link{j}", pos=[offset, 0, 0])
            body.mass = link_mass * share
            body.ipos = [length / 2, 0, 0]
            body.inertia = _box_inertia(link_mass * share, length, arm.section_height, arm.section_thickness)
            body.explicitinertial = True
            hinge = body.add_joint(
                name=f"seg{i}_hinge{j}",
                type=mujoco.mjtJoint.mjJNT_HINGE,
                axis=[0, 0, 1],
            )
            hinge.stiffness = [stiffness, 0, 0]  # MuJoCo 4: (stiffness, quadratic, cubic)
            hinge.damping = [arm.material_damping * stiffness, 0, 0]
            hinge.armature = model.armature
            tendon.wrap_joint(f"seg{i}_hinge{j}", 1.0)
            body.add_geom(
                name=f"seg{i}_link{j}_geom",
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                fromto=[0, 0, 0, length, 0, 0],
                size=[half_height],
                rgba=_SEGMENT_RGBA[i % 2],
                contype=0,
                conaffinity=0,
                mass=0,
            )
            if j == K - 1:  # the segment's end marker sits half a link past its last hinge
                body.add_site(name=f"marker{i + 1}", pos=[link / 2, 0, 0], size=[_MARKER_RADIUS], rgba=_MARKER_RGBA)
            parent, offset = body, link
        actuator = spec.add_actuator(name=f"seg{i}_moment", target=f"seg{i}_bend")
        actuator.trntype = mujoco.mjtTrn.mjTRN_TENDON
        actuator.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        actuator.gainprm[0] = 1.0  # ctrl is the bending moment, N m
        actuator.biastype = mujoco.mjtBias.mjBIAS_NONE

    for m in range(1, arm.n_segments + 1):
        for axis, gear in (("x", [1, 0, 0, 0, 0, 0]), ("y", [0, 1, 0, 0, 0, 0])):
            drag = spec.add_actuator(name=f"marker{m}_drag_{axis}", target=f"marker{m}")
            drag.trntype = mujoco.mjtTrn.mjTRN_SITE
            drag.gear = gear
            drag.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            drag.gainprm[0] = 0.0
            drag.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            drag.biasprm[2] = -arm.transfer_drag  # force = -c * (site velocity along axis)
    if friction:
        add_transfer_friction(spec, arm.n_segments)

    for m in range(arm.n_segments + 1):
        spec.add_sensor(
            name=f"marker{m}_pos",
            type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=f"marker{m}",
        )
    for i in range(arm.n_segments):
        spec.add_sensor(
            name=f"seg{i}_bend_angle",
            type=mujoco.mjtSensor.mjSENS_TENDONPOS,
            objtype=mujoco.mjtObj.mjOBJ_TENDON,
            objname=f"seg{i}_bend",
        )
    return spec


FRICTION_STIFFNESS = 200.0
"""Pre-sliding stiffness of a ball transfer, N/m: the friction holds a foot within
F / k (25 um at 5 mN) of its anchor before it slides. Stiff enough to be stiction,
soft enough for the explicit step (k dt^2 / m ~ 0.2 at the tip)."""
FRICTION_DAMPING = 1.0
"""Damping of the pre-sliding spring, N s/m (damping ratio about 0.5 at the tip)."""


def add_transfer_friction(spec: mujoco.MjSpec, n_segments: int) -> None:
    """Ball-transfer friction at every foot (segment end), as elasto-plastic springs.

    Per foot and axis, an actuator on the marker site, measured against the
    world site ``table`` (so its length is the foot's x or y): force =
    ``k (ctrl - length) - c velocity`` clamped to ``forcerange``, where ctrl is
    the foot's friction anchor. Below the limit it is a stiff spring (the foot
    sticks); at the limit it is Coulomb friction F opposing the slide. The
    simulator sets the anchors and limits once a control period (the slip
    update of the anchor, :func:`softarm_gym.physics.sim.update_friction`). Names:
    ``marker{m}_friction_{x,y}``. Friction is a box in x and y (up to sqrt 2
    larger on the diagonals), as MuJoCo's per-axis force limits allow.
    """
    spec.worldbody.add_site(name="table", size=[0.001], rgba=[0, 0, 0, 0])
    for m in range(1, n_segments + 1):
        for axis, gear in (("x", [1, 0, 0, 0, 0, 0]), ("y", [0, 1, 0, 0, 0, 0])):
            act = spec.add_actuator(name=f"marker{m}_friction_{axis}", target=f"marker{m}", refsite="table")
            act.trntype = mujoco.mjtTrn.mjTRN_SITE
            act.gear = gear
            act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            act.gainprm[0] = FRICTION_STIFFNESS
            act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            act.biasprm[1] = -FRICTION_STIFFNESS
            act.biasprm[2] = -FRICTION_DAMPING
            act.forcelimited = True
            act.forcerange = [-1e-12, 1e-12]  # (practically) none until the simulator sets the limits


def robot_xml(arm: ArmParams | None = None, model: ModelParams | None = None) -> str:
    """MJCF text of the arm alone (the canonical ``assets/softarm.xml`` for defaults)."""
    return robot_spec(arm, model).to_xml()


_SCENE_TEMPLATE = """<mujoco model="softarm_scene">
  <!-- Scene for the planar soft arm: table, light, top-down camera, target marker.
       Generated by softarm_gym.physics.model.scene_xml(); the arm is included from {robot}. -->
  <include file="{robot}"/>
  <statistic center="0 0.09 0" extent="0.25"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.35 0.35 0.35" specular="0 0 0"/>
    <quality shadowsize="0" offsamples="0"/>
    <global offwidth="640" offheight="640"/>
  </visual>
  <asset>
    <material name="table" rgba="0.92 0.92 0.90 1" reflectance="0"/>
  </asset>
  <worldbody>
    <light name="top_light" pos="0 0.08 1.0" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="floor" type="plane" size="0.4 0.4 0.01" pos="0 0.05 -0.0125" material="table" contype="0" conaffinity="0"/>
    <camera name="top" pos="0 0.09 0.29" quat="1 0 0 0" fovy="45"/>
    <body name="target" mocap="true" pos="0 0.198 0">
      <site name="target_site" type="sphere" size="0.004" rgba="0.85 0.1 0.7 0.9"/>
      <geom name="target_heading" type="box" size="0.012 0.0015 0.001" pos="0.012 0 0.011" rgba="0.85 0.1 0.7 0.9" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
"""


def scene_xml(robot_file: str = ROBOT_FILE) -> str:
    """MJCF text of the scene that includes the robot file (canonical ``assets/scene.xml``)."""
    return _SCENE_TEMPLATE.format(robot=robot_file)


def build_model(
    arm: ArmParams | None = None, model: ModelParams | None = None, friction: bool = False
) -> mujoco.MjModel:
    """Compile scene + arm for the given parameters (what the simulator runs)."""
    robot = robot_spec(arm, model, friction).to_xml()
    return mujoco.MjModel.from_xml_string(scene_xml(), {ROBOT_FILE: robot.encode()})


def assets_dir() -> Path:
    """Folder holding the shipped MJCF files (inside the installed package, or the repo's ``assets/``)."""
    packaged = Path(str(resources.files("softarm_gym"))) / "assets"
    if (packaged / SCENE_FILE).is_file():
        return packaged
    return Path(__file__).resolve().parents[2] / "assets"


def write_assets(folder: Path | str | None = None) -> list[Path]:
    """Regenerate the canonical asset files from the default parameters."""
    folder = Path(folder) if folder is not None else assets_dir()
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in ((ROBOT_FILE, robot_xml()), (SCENE_FILE, scene_xml())):
        path = folder / name
        path.write_text(text)
        written.append(path)
    return written


if __name__ == "__main__":  # python -m softarm_gym.physics.model  -> regenerate assets/
    for p in write_assets():
        print(f"wrote {p}")
