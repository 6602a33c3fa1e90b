cd /work
# heldout-ood-long with LONG_SIDE 16 cm instead of 12 (elongated's default patched for this process only)
R='import sys, runpy; import spartn.sim.objects as o; o.elongated.__defaults__ = (0.16,); sys.argv = ["rotation_probe.py"] + sys.argv[1:]; runpy.run_path("/work/main/scripts/rotation_probe.py", run_name="__main__")'
/usr/bin/time -f '%e s wall' /work/main/.venv/bin/python -c "$R" expert heldout-ood-long --out runs/rotprobe/expert-long16-norot > runs/long16-norot.log 2>&1 &
/usr/bin/time -f '%e s wall' /work/main/.venv/bin/python -c "$R" expert heldout-ood-long --out runs/rotprobe/expert-long16-rot --keep-rotation > runs/long16-rot.log 2>&1
wait
