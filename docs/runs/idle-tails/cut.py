"""Copy a collected HDF5 with every demo cut before its first close label (issue 16, the idle-tail probe).

In pl10d's demos that reach the grasp at step 20 without the depth heuristic firing, the expert says close
and the same state repeats with a zero-motion close label to the 40-step cap. The other demos end when the
heuristic fires and hold no close label. This keeps steps 0 .. first_close - 1 of the first kind, so every
demo ends as the second kind do; the new last step gets done = 1 and the demo's own final reward.

    python cut.py IN.hdf5 OUT.hdf5
"""
import json
import os
import sys

import h5py
import numpy as np

src, dst = sys.argv[1], sys.argv[2]
cut = {}
with h5py.File(src, "r") as fi, h5py.File(dst + ".tmp", "w") as fo:
    for k, v in fi.attrs.items():
        fo.attrs[k] = v
    for k in fi:
        if k != "data":
            fi.copy(fi[k], fo, name=k)  # mask/ (train / valid split), spartn/gripper_mask
    di = fi["data"]
    do = fo.create_group("data")
    for k, v in di.attrs.items():
        do.attrs[k] = v
    total = 0
    for name in di:
        g = di[name]
        a = g["actions"][:]
        close = np.flatnonzero(a[:, 6] > 0)
        n = int(close[0]) if len(close) else len(a)
        cut[name] = [len(a), n]
        go = do.create_group(name)
        for k, v in g.attrs.items():
            go.attrs[k] = v
        go.attrs["num_samples"] = np.int64(n)
        go.create_dataset("actions", data=a[:n])
        r, d = g["rewards"][:n].copy(), g["dones"][:n].copy()
        r[-1], d[-1] = g["rewards"][-1], 1
        go.create_dataset("rewards", data=r)
        go.create_dataset("dones", data=d)
        for k, v in g["obs"].items():
            go.create_dataset(f"obs/{k}", data=v[:n], compression=v.compression, chunks=v.chunks)
        total += n
    do.attrs["total"] = total
os.replace(dst + ".tmp", dst)
print(json.dumps({"file": src, "total": total, "cut": {k: v for k, v in cut.items() if v[0] != v[1]}}))
