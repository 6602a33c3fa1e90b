"""External simulators behind the interface of the bundled benchmark (issue 25).

:mod:`spartn.envs.robosuite` wraps robosuite's Lift and PickPlaceCan (the simulator behind robomimic's standard
tasks) so that they give Algorithm 1 the same inputs :class:`spartn.sim.scene.GraspScene` gives: wrist images,
``T_world_ee``, ``T_ee_cam`` and K, the gripper mask M, an oracle render with the robot hidden, our relative SE(3)
action, and success. :mod:`spartn.envs.robosuite_expert` is its scripted expert. Both need the optional
``[robosuite]`` extra; importing this package imports nothing heavy.

Layering (DESIGN §4): a simulator stage beside ``spartn.sim``. It imports only ``geometry`` and ``data``, and no
library stage imports it.
"""
