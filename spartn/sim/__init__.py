"""The bundled PyBullet eye-in-hand grasping benchmark (DESIGN §5): scene, objects, expert, DART collection.

Produces Algorithm 1's inputs (demonstrations τ, ``T_ee_cam``, the gripper mask M) and the oracle renderer.
Import submodules directly (``spartn.sim.scene``, ``spartn.sim.collect``); this package imports nothing heavy.
"""
