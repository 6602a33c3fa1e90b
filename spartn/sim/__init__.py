"""The bundled PyBullet eye-in-hand grasping benchmark (DESIGN §5): scene, objects, expert, DART collection.

Produces Algorithm 1's inputs (demonstrations τ, ``T_ee_cam``, the gripper mask M) and the oracle renderer.
Import submodules directly (``spartn.sim.scene``, ``spartn.sim.collect``); this package imports nothing heavy.
"""

import os as _os


def _import_pybullet_quietly() -> None:
    """pybullet's C extension prints its build time on fd 2 at import; swallow that line so stderr carries only
    our own messages (a bad flag gives exactly one error line), in every process that uses the simulator."""
    saved = _os.dup(2)
    devnull = _os.open(_os.devnull, _os.O_WRONLY)
    try:
        _os.dup2(devnull, 2)
        import pybullet  # noqa: F401
    finally:
        _os.dup2(saved, 2)
        _os.close(saved)
        _os.close(devnull)


_import_pybullet_quietly()
