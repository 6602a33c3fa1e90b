"""``spartn bench scan``: what the pre-demo scan (paper §5.1, :mod:`spartn.sim.scan`) adds to what the training
views see, against what it costs, for several scan sizes K on the same demos.

Per demo and K: the perturbed views of the static window that :func:`spartn.nerf.audit.audit_field` scores
(2 per step, α = 0.2 rad, β = 3 mm, the same seeds), and the share of their pixels (gripper left out) whose surface
point no training view (static window, plus the first K scan views) saw unmasked and unoccluded
(:func:`spartn.nerf.audit.observed_pixels`, on the oracle's depth). The cost is the scan's views and the seconds
the simulator took to make them (on a robot: K moves to a pose and back).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from spartn.nerf.audit import observed_pixels, perturbed_cameras


def bench_scan(ks=(0, 5, 10, 15, 25), n_demos: int = 6, data=None, seed: int = 0, workdir=None,
               per_step: int = 2) -> dict:
    """Unobserved share of perturbed views with each scan size in ``ks`` on ``n_demos`` demos (from ``data``,
    else collected from the train objects with ``seed``). Returns ``{"ks", "demos", "unobserved_fraction_mean":
    {K: …}, "scan_views_mean": {K: …}, "scan_seconds_mean": {K: …}, "per_demo": [...]}``."""
    import tempfile

    from spartn.data import demo_names, load_demos
    from spartn.sim.benchmarks import scene_from_attrs
    from spartn.sim.scan import scan_views

    ks = sorted({int(k) for k in ks})
    tmpdir = tempfile.TemporaryDirectory(prefix="spartn-bench-scan-") if workdir is None else None
    work = Path(workdir or tmpdir.name)
    try:
        if data is None:
            from spartn.sim.collect import collect

            data = collect("train", episodes=n_demos, seed=seed, out=work / "demos.hdf5", quiet=True)
        rows = []
        for name in demo_names(data)[:n_demos]:
            (demo,), meta = load_demos(data, [name], check=False)
            cam, M = meta.camera, np.asarray(meta.gripper_mask, bool)
            if not demo.attrs.get("scene"):
                raise ValueError(f"{data}: {name}: no scene attribute (a simulator demo is needed)")
            scene = scene_from_attrs(demo.attrs["scene"])
            try:
                train = demo.static_window()
                rng = np.random.default_rng(np.random.SeedSequence([seed, int(name.rsplit("_", 1)[1])]))
                T = perturbed_cameras(demo, cam, train, rng, per_step, 0.2, 0.003)
                _, depth = scene.render_wrist(T)
                T_train = demo.T_world_cam(cam)[train]
                _, depth_train = scene.render_wrist(T_train)
                row = {"demo": name, "unobserved_fraction": {}, "scan_views": {}, "scan_seconds": {}}
                for k in ks:
                    t0 = time.perf_counter()
                    views = scan_views(scene, k)
                    seconds = time.perf_counter() - t0
                    S = np.zeros((0, 4, 4)) if views is None else views["T_world_ee"] @ cam.T_ee_cam
                    src_T, src_depth = T_train, depth_train
                    if len(S):
                        src_T = np.concatenate([S, T_train])
                        src_depth = np.concatenate([scene.render_wrist(S)[1], depth_train])
                    seen = observed_pixels(T, depth, src_T, src_depth, cam.K, M)
                    row["unobserved_fraction"][k] = float(np.mean(~seen[:, ~M]))
                    row["scan_views"][k] = len(S)
                    row["scan_seconds"][k] = seconds
            finally:
                scene.close()
            rows.append(row)

        def mean(key):
            return {k: float(np.mean([r[key][k] for r in rows])) for k in ks}

        return {"ks": ks, "demos": len(rows), "unobserved_fraction_mean": mean("unobserved_fraction"),
                "scan_views_mean": mean("scan_views"), "scan_seconds_mean": mean("scan_seconds"), "per_demo": rows}
    finally:
        if tmpdir is not None:
            tmpdir.cleanup()


__all__ = ["bench_scan"]
