"""The composed Meta-World scene: one Sawyer table with a drawer, a door, a button and a window.

The MJCF is composed in memory from the asset files that the ``metaworld`` package
ships (nothing of Meta-World is copied into this repository): the shared table scene,
the Sawyer arm, and the object bodies of Meta-World v3's ``drawer-close``,
``door-open``, ``button-press-topdown`` and ``window-open`` tasks, placed side by side
so that every handle is inside the hand's mocap box and no task's motion sweeps
through another object.

Layout on the table (x to the robot's right, y away from it; metres)::

      y=0.82..0.95  window (sash slides +x)  drawer (pushed in +y)  door box, hinge at left
      y=0.51        button box (pressed down)                       door swings open toward -y
                    x=-0.43                  x=-0.04                x=+0.38
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

import wldm  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco


def metaworld_assets_dir() -> str:
    """Absolute path of the ``assets`` folder of the installed ``metaworld`` package."""
    import metaworld

    return os.path.join(os.path.dirname(os.path.abspath(metaworld.__file__)), "assets")


@dataclass(frozen=True)
class SceneLayout:
    """Nominal world positions of the four object bodies, and their reset jitter.

    The positions are those of the bodies ``drawer``, ``door``, ``box`` (button) and
    ``window``, as in Meta-World's single-task models.  ``jitter`` is the half-width
    (metres) of the uniform offset added in x and y at every reset.
    """

    drawer: tuple[float, float, float] = (-0.04, 0.88, 0.0)  # +jitter stays off the back wall
    door: tuple[float, float, float] = (0.38, 0.95, 0.15)
    button: tuple[float, float, float] = (-0.31, 0.51, 0.12)
    window: tuple[float, float, float] = (-0.43, 0.82, 0.202)
    jitter: float = 0.02

    def nominal(self) -> dict[str, np.ndarray]:
        """Body name -> nominal position."""
        return {
            "drawer": np.asarray(self.drawer, dtype=np.float64),
            "door": np.asarray(self.door, dtype=np.float64),
            "box": np.asarray(self.button, dtype=np.float64),
            "window": np.asarray(self.window, dtype=np.float64),
        }


# Hand (mocap) box.  Meta-World's single-task box is x in [-0.5, 0.5]; four objects
# side by side need 1.2 m of table (the door alone sweeps 0.6 m when it opens), so x
# is widened to +-0.6, which the Sawyer reaches with the hand pointing down.
HAND_LOW = np.array([-0.6, 0.40, 0.05])
HAND_HIGH = np.array([0.6, 1.0, 0.5])
HAND_INIT = np.array([0.0, 0.6, 0.2])

_DEPENDENCIES = (
    "drawer_dependencies.xml",
    "doorlock_dependencies.xml",
    "buttonbox_dependencies.xml",
    "window_dependencies.xml",
    "xyz_base_dependencies.xml",
)


def compose_xml(layout: SceneLayout = SceneLayout()) -> str:
    """The composed MJCF as a string; include paths point into the metaworld package."""
    assets = metaworld_assets_dir()
    sawyer_dir = os.path.join(assets, "sawyer_xyz")  # Meta-World's relative paths start here
    obj = os.path.join(assets, "objects", "assets")
    pos = {k: " ".join(f"{v:.4f}" for v in p) for k, p in layout.nominal().items()}
    deps = "\n".join(f'  <include file="{os.path.join(obj, d)}"/>' for d in _DEPENDENCIES)
    return f"""<mujoco model="wldm_metaworld_multi">
  <compiler meshdir="{sawyer_dir}" texturedir="{sawyer_dir}"/>
  <include file="{os.path.join(assets, 'scene', 'basic_scene.xml')}"/>
{deps}
  <worldbody>
    <include file="{os.path.join(obj, 'xyz_base.xml')}"/>
    <camera name="wldm_front" mode="fixed" pos="0 0.1 1.5" xyaxes="1 0 0 0 1.4 0.55" fovy="50"/>
    <body name="drawer" pos="{pos['drawer']}">
      <include file="{os.path.join(obj, 'drawer.xml')}"/>
    </body>
    <body name="door" pos="{pos['door']}">
      <include file="{os.path.join(obj, 'doorlockB.xml')}"/>
    </body>
    <body name="box" euler="-1.57 0 0" pos="{pos['box']}">
      <include file="{os.path.join(obj, 'buttonbox.xml')}"/>
      <site name="buttonStart" pos="0 -0.1935 0" size="0.005" rgba="0 0.8 0 1"/>
      <site name="hole" pos="0 -0.1 0" size="0.005" rgba="0 0.8 0 1"/>
    </body>
    <body name="window" pos="{pos['window']}">
      <include file="{os.path.join(obj, 'window_horiz.xml')}"/>
    </body>
  </worldbody>
  <actuator>
    <position ctrllimited="true" ctrlrange="-1 1" joint="r_close" kp="400" user="1"/>
    <position ctrllimited="true" ctrlrange="-1 1" joint="l_close" kp="400" user="1"/>
  </actuator>
  <equality>
    <weld body1="mocap" body2="hand" solref="0.02 1"/>
  </equality>
</mujoco>
"""


@lru_cache(maxsize=8)
def _compiled(layout: SceneLayout) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(compose_xml(layout))


def build_model(layout: SceneLayout = SceneLayout(), fast_render: bool = True) -> mujoco.MjModel:
    """Compile the composed scene (cached per layout) and return a private copy.

    Args:
        layout: object placement.
        fast_render: turn shadows and multisampling off (about 6x faster offscreen
            rendering on a CPU rasteriser, at a small visual cost).
    """
    model = _compiled(layout).__copy__()
    # The hand follows the mocap body exactly (zero relative pose), as in Meta-World's
    # ``reset_mocap_welds``; the compiled default would keep the qpos0 offset.
    for i in range(model.neq):
        if model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD:
            model.eq_data[i] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 5.0)
    if fast_render:
        model.vis.quality.shadowsize = 0
        model.vis.quality.offsamples = 0
        for i in range(model.nlight):
            model.light_castshadow[i] = 0
    return model
