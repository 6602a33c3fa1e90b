"""Which simulator an episode runs in: the bundled PyBullet benchmark, or robosuite (issue 25), behind one interface.

Collection (:mod:`spartn.sim.collect`), evaluation (:mod:`spartn.eval.rollout`), DAgger (:mod:`spartn.eval.dagger`)
and the oracle synthesizer see a *scene* (``reset``/``observe``/``step``/``apply``/``render_wrist``/…) and an
*expert* (``reset()``, ``act(scene)``). The objects decide which simulator builds them:

* the object sets of :mod:`spartn.sim.objects` (``train``, ``heldout-ood``, a URDF, …) → :class:`GraspScene`;
* ``robosuite:Lift`` or ``robosuite:PickPlaceCan`` → :class:`spartn.envs.robosuite.RobosuiteScene` with its
  scripted expert :class:`spartn.envs.robosuite_expert.RobosuiteExpert`. Its "object" is the task, whose own
  placement robosuite draws from the episode's scene seed.

A scene's config is :class:`spartn.sim.scene.SceneConfig` or :class:`spartn.envs.robosuite.RobosuiteConfig`; as a
dict (what worker processes and ``env_args`` carry), robosuite's says ``"benchmark": "robosuite"``.
"""

from __future__ import annotations

from spartn.sim.objects import ROBOSUITE_PREFIX, ObjectSetError, ObjectSpec

ROBOSUITE = "robosuite"
#: The one expert robosuite has (its demos' ``expert`` attribute).
ROBOSUITE_EXPERT = "robosuite-scripted"


def robosuite_task(objs: list[ObjectSpec]) -> str | None:
    """The robosuite task ``objs`` name, or None for PyBullet objects. Raises :class:`ObjectSetError` for a mix,
    or for several tasks (one scene runs one task)."""
    tasks = {o.path[len(ROBOSUITE_PREFIX):] for o in objs if o.path.startswith(ROBOSUITE_PREFIX)}
    if not tasks:
        return None
    if len(tasks) > 1 or len(tasks) != len({o.name for o in objs}):
        raise ObjectSetError(f"--objects {', '.join(o.name for o in objs)}: a robosuite task runs alone "
                             "(one task per collection or evaluation, no PyBullet objects beside it)")
    return tasks.pop()


def scene_config(objs: list[ObjectSpec], height: int = 96, width: int = 96, close: str = "policy"):
    """The default scene config for ``objs`` at this image size. ``close``: who closes the gripper
    (:attr:`SceneConfig.close`; robosuite's :attr:`~spartn.envs.robosuite.RobosuiteConfig.close` takes
    ``"policy"`` and, on Lift, ``"depth"``: ``"env"`` is refused)."""
    task = robosuite_task(objs)
    if task is None:
        from spartn.sim.scene import SceneConfig

        return SceneConfig(height=int(height), width=int(width), close=close)
    if close == "env":
        raise ValueError(f"close={close!r}: robosuite has no close where a close lifts; use close='policy' or, on "
                         f"Lift, close='depth' with {task}")
    from spartn.envs.robosuite import RobosuiteConfig

    return RobosuiteConfig(task=task, height=int(height), width=int(width), close=close)


def config_from_dict(d: dict | None):
    """A scene config from its dict (``to_dict()``), of the simulator the dict names."""
    if d and d.get("benchmark") == ROBOSUITE:
        from spartn.envs.robosuite import RobosuiteConfig

        return RobosuiteConfig.from_dict(d)
    from spartn.sim.scene import SceneConfig

    return SceneConfig.from_dict(d)


def is_robosuite(config) -> bool:
    return type(config).__name__ == "RobosuiteConfig"


def make_scene(config):
    """A scene for a config object or dict (:func:`config_from_dict`)."""
    if config is None or isinstance(config, dict):
        config = config_from_dict(config)
    if is_robosuite(config):
        from spartn.envs.robosuite import RobosuiteScene

        try:
            return RobosuiteScene(config)
        except ModuleNotFoundError as err:
            if err.name not in ("robosuite", "mujoco"):
                raise
            from spartn.errors import SpartnInputError

            raise SpartnInputError(f"robosuite:{config.task} needs the [robosuite] extra ({err.name} is not "
                                   "installed): bash scripts/bootstrap.sh --robosuite (docs/robosuite.md)") from None
    from spartn.sim.scene import GraspScene

    return GraspScene(config)


def reset_scene(scene, obj: ObjectSpec, seed: int) -> None:
    """Start an episode on ``obj`` from scene seed ``seed`` (robosuite's object is its task's own)."""
    if is_robosuite(scene.config):
        if obj.name != scene.config.task:
            raise ValueError(f"object {obj.name!r} is not this robosuite scene's task {scene.config.task!r}")
        scene.reset(int(seed))
    else:
        scene.reset(obj, int(seed))


def scene_object_name(scene) -> str | None:
    """The name of the object an episode of ``scene`` grasps (a robosuite scene's is its task), or None."""
    if is_robosuite(scene.config):
        return scene.config.task
    obj = getattr(scene, "obj", None)
    return obj.name if obj is not None else None


def make_expert(config, name: str = "deadline", relabel: bool = False):
    """The scripted expert for the scene ``config`` builds: :func:`spartn.sim.expert.make_expert` (``name``) on
    PyBullet; robosuite's own, stateless expert (its ``name`` is :data:`ROBOSUITE_EXPERT` or a PyBullet default)."""
    if isinstance(config, dict):
        config = config_from_dict(config)
    if is_robosuite(config):
        from spartn.envs.robosuite_expert import RobosuiteExpert

        return RobosuiteExpert()
    from spartn.sim.expert import make_expert as pybullet_expert

    return pybullet_expert(name, relabel=relabel)


def expert_name(config, name: str) -> str:
    """The name a dataset records for the expert :func:`make_expert` builds."""
    return ROBOSUITE_EXPERT if is_robosuite(config) else name


def scene_from_attrs(attrs: dict | str):
    """Rebuild a demo's static scene from ``Demo.attrs["scene"]``, in the simulator that recorded it (the oracle
    synthesizer's and the ``expert`` label rule's)."""
    if isinstance(attrs, str):
        import json

        attrs = json.loads(attrs)
    if (attrs.get("config") or {}).get("benchmark") == ROBOSUITE:
        from spartn.envs.robosuite import RobosuiteScene

        return RobosuiteScene.from_scene_attrs(attrs)
    from spartn.sim.scene import GraspScene

    return GraspScene.from_scene_attrs(attrs)


def config_from_meta(meta):
    """The scene config a dataset was collected with (its ``env_args``), at the dataset's image size."""
    env = meta.env_args or {}
    if "spartn_config" in env:  # what RobosuiteScene.env_args stores
        cfg = config_from_dict({**env["spartn_config"], "benchmark": ROBOSUITE})
    else:
        cfg = config_from_dict(env.get("env_kwargs", {}))  # what spartn.sim.collect stores
    cfg.height, cfg.width = int(meta.camera.height), int(meta.camera.width)
    return cfg


__all__ = ["ROBOSUITE", "ROBOSUITE_EXPERT", "ROBOSUITE_PREFIX", "config_from_dict", "config_from_meta",
           "expert_name", "is_robosuite", "make_expert", "make_scene", "reset_scene",
           "robosuite_task", "scene_config", "scene_from_attrs", "scene_object_name"]
