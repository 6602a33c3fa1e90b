"""Expert and random success with the solid table (GraspScene._move_on_solid_table), on the scenes of
docs/runs/depth-close/depth_probe.py: `python docs/runs/solid-table/table_probe.py 40 depth,env`."""
import json, sys, time
sys.path.insert(0, "docs/runs/depth-close")
from depth_probe import run  # noqa: E402

if __name__ == "__main__":
    n, closes = int(sys.argv[1]), sys.argv[2].split(",")
    for close in closes:
        for set_name in ("train", "heldout-ood"):
            t = time.time(); r = run(set_name, n, close); r["seconds"] = round(time.time() - t, 1)
            print(json.dumps(r), flush=True)
    r = run("heldout-ood", n, closes[0], "random"); print(json.dumps(r), flush=True)
