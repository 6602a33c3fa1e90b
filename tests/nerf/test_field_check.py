"""A cached field is reused only for the inputs it was fitted on (issue 22): the hash it stores is recomputed from
the demo at hand, so a field of another scene, or of a demo whose images changed by one byte, is refused."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from spartn.cli import app
from spartn.data import DatasetMeta, StaleArtefactError, load_demos, write_demos
from spartn.geometry import DEFAULT_ACTION_SCALE
from spartn.nerf import fit_many
from spartn.nerf.demo import check_fields, field_match
from spartn.nerf.field import read_field_header
from tests.conftest import make_camera, make_demo
from tests.nerf.conftest import tiny_config

IMAGES = "data/demo_0/obs/robot0_eye_in_hand_image"


def micro_config(**kw):
    """Three optimisation steps on a 16³ grid: what is checked here is the cache logic, not the field."""
    return tiny_config(steps=3, rays_per_step=256, grid_schedule=((0.0, 16),), occupancy_res=16, **kw)


def write_set(path, seed: int, lengths=(6, 5)):
    """A DESIGN §3 file of random-image demos named demo_0, demo_1, …: another seed is another scene."""
    camera = make_camera()
    rng = np.random.default_rng(seed)
    demos = [make_demo(rng, i, n, camera) for i, n in enumerate(lengths)]
    mask = np.zeros((camera.height, camera.width), bool)
    mask[-5:, 10:22] = True
    return write_demos(path, demos, DatasetMeta(camera=camera, gripper_mask=mask, action_scale=DEFAULT_ACTION_SCALE),
                       valid_fraction=0.0)


def test_one_changed_byte_of_a_training_image_refuses_the_old_field(tmp_path):
    data = write_set(tmp_path / "demos.hdf5", seed=0)
    fields = fit_many(data, None, tmp_path / "nerfs", micro_config(), quiet=True)
    assert fields.actions == {"demo_0": "fitted", "demo_1": "fitted"}
    train_steps = read_field_header(fields["demo_0"])["info"]["train_steps"]
    assert read_field_header(fields["demo_0"])["info"]["dataset"] == "demos.hdf5"
    before = {n: p.read_bytes() for n, p in fields.items()}

    edited = shutil.copy(data, tmp_path / "edited.hdf5")
    with h5py.File(edited, "a") as f:
        img = f[IMAGES]
        k = train_steps[1]
        value = int(img[k, 0, 0, 0])  # row 0 is outside the gripper mask (the bottom 5 rows): a real input
        img[k, 0, 0, 0] = (value + 1) % 256
    with pytest.raises(StaleArtefactError) as err:
        fit_many(edited, None, tmp_path / "nerfs", micro_config(), quiet=True)
    msg = str(err.value)
    assert "demo_0.field was fitted on other inputs" in msg and "edited.hdf5" in msg and "\n" not in msg

    # The untouched demo still matches; the edited one is "other" (not merely other settings).
    meta_demos, meta = load_demos(edited)
    for demo, expected in zip(meta_demos, ("other", "same"), strict=True):
        status, _ = field_match(read_field_header(fields[demo.name]), demo, meta.camera, meta.gripper_mask)
        assert status == expected, demo.name
    # The refusal came before any fit: both field files are as they were, byte for byte.
    assert {n: p.read_bytes() for n, p in fields.items()} == before


def test_a_changed_gripper_pixel_is_not_a_changed_input(tmp_path):
    """Masked pixels never reach the loss (paper §3.3), and the hash zeroes them: the field stays valid."""
    data = write_set(tmp_path / "demos.hdf5", seed=0)
    fit_many(data, [0], tmp_path / "nerfs", micro_config(), quiet=True)
    with h5py.File(data, "a") as f:
        f[IMAGES][0, -1, 15, 0] = (int(f[IMAGES][0, -1, 15, 0]) + 1) % 256  # inside mask[-5:, 10:22]
    assert fit_many(data, [0], tmp_path / "nerfs", micro_config(), quiet=True).actions == {"demo_0": "reused"}


def test_foreign_fields_refused_refit_saves_and_other_settings_refit(tmp_path):
    ok = write_set(tmp_path / "ok.hdf5", seed=0)
    other = write_set(tmp_path / "other.hdf5", seed=1)  # same demo names, other scenes
    nerfs = tmp_path / "nerfs_ok"
    fit_many(ok, None, nerfs, micro_config(), quiet=True)
    before = {p.name: p.read_bytes() for p in nerfs.iterdir()}
    with pytest.raises(StaleArtefactError, match="nerfs_ok/demo_0.field was fitted on other inputs"):
        check_fields(other, ["demo_0", "demo_1"], nerfs)
    with pytest.raises(StaleArtefactError):
        fit_many(other, None, nerfs, micro_config(), quiet=True)
    assert {p.name: p.read_bytes() for p in nerfs.iterdir()} == before  # nothing overwritten

    again = fit_many(other, None, nerfs, micro_config(), quiet=True, refit=True)
    assert again.actions == {"demo_0": "refitted", "demo_1": "refitted"}
    demos, meta = load_demos(other)
    for d in demos:
        assert field_match(read_field_header(again[d.name]), d, meta.camera, meta.gripper_mask)[0] == "same"

    # The same demos with another config: this demo's field, other settings: refitted without a flag.
    seeded = fit_many(other, [0], nerfs, micro_config(seed=7), quiet=True)
    assert seeded.actions == {"demo_0": "refitted"}
    assert read_field_header(seeded["demo_0"])["config"]["seed"] == 7


def test_fit_nerf_cli_foreign_folder_is_one_line_and_refit_says_so(tmp_path):
    ok = write_set(tmp_path / "ok.hdf5", seed=0)
    other = write_set(tmp_path / "other.hdf5", seed=1)
    nerfs = tmp_path / "nerfs"
    args = ["--out", str(nerfs), "--iters", "3", "--quiet", "--device", "cpu", "--threads", "1"]
    first = CliRunner().invoke(app, ["fit-nerf", str(ok), *args])
    assert first.exit_code == 0, first.output
    assert f"2 fields in {nerfs}: 2 fitted, 0 refitted (other settings or --refit), 0 reused" in first.output
    refused = CliRunner().invoke(app, ["fit-nerf", str(other), *args])
    assert refused.exit_code != 0 and "use --refit or another --out" in str(refused.exception)
    refit = CliRunner().invoke(app, ["fit-nerf", str(other), *args, "--refit"])
    assert refit.exit_code == 0, refit.output
    assert "0 fitted, 2 refitted (other settings or --refit), 0 reused" in refit.output


def test_the_device_kind_keys_a_field_and_the_cpu_keys_as_before(tmp_path):
    """CPU and CUDA fields differ in their last bits, so a field is reused only on the kind of device it was fitted
    on; CPU fields hash as they did before devices were keyed (existing caches stay valid). No GPU here: a CUDA field
    is stood in for by a CPU field's header relabelled as the fit would have written it."""
    from spartn.nerf.demo import demo_training_views
    from spartn.nerf.field import FieldConfig
    from spartn.nerf.train import input_hash

    data = write_set(tmp_path / "demos.hdf5", seed=0)
    fields = fit_many(data, [0], tmp_path / "nerfs", micro_config(), quiet=True, device="cpu")
    (demo,), meta = load_demos(data, ["demo_0"])
    header = read_field_header(fields["demo_0"])
    assert header["info"]["device"] == "cpu"
    images, T, _, _, _ = demo_training_views(demo, meta.camera, FieldConfig.from_dict(header["config"]))
    cfg = FieldConfig.from_dict(header["config"])
    cpu_hash = input_hash(images, T, meta.camera.K, meta.gripper_mask, cfg)
    assert cpu_hash == header["input_hash"] == input_hash(images, T, meta.camera.K, meta.gripper_mask, cfg, "cpu")
    cuda_hash = input_hash(images, T, meta.camera.K, meta.gripper_mask, cfg, "cuda:1")
    assert cuda_hash != cpu_hash and cuda_hash == input_hash(images, T, meta.camera.K, meta.gripper_mask, cfg, "cuda")

    def match(h, device):
        return field_match(h, demo, meta.camera, meta.gripper_mask, micro_config(), device=device)

    assert match(header, "cpu") == ("same", "") and match(header, None) == ("same", "")
    assert match(header, "cuda") == ("settings", "fitted on cpu (asked cuda)")
    on_cuda = {**header, "input_hash": cuda_hash, "info": {**header["info"], "device": "cuda:0"}}
    assert match(on_cuda, "cuda:1") == ("same", "")  # the kind counts, not the index
    assert match(on_cuda, "cpu") == ("settings", "fitted on cuda (asked cpu)")
    assert match(on_cuda, None) == ("same", "")  # no device asked: whatever it was fitted on
    # A field claiming CUDA with a CPU hash is not this demo's field under its own device.
    assert match({**header, "info": {**header["info"], "device": "cuda:0"}}, None)[0] == "other"
    # fit_many on the CPU again: the CPU field is reused.
    assert fit_many(data, [0], tmp_path / "nerfs", micro_config(), quiet=True, device="cpu").actions == {
        "demo_0": "reused"}


def test_the_cell_weights_move_with_the_field():
    """`field.to(device)` moves every tensor of the field, the occupancy statistics included (a buffer, not an
    attribute); they are no part of the field's state. The meta device stands in for a GPU."""
    import torch

    from spartn.nerf.field import Field

    field = Field(micro_config(), np.zeros(3), np.ones(3), 16)
    assert "_cell_weight" in dict(field.named_buffers()) and "_cell_weight" not in field.state_dict()
    moved = field.to("meta")
    assert {t.device.type for t in (*moved.parameters(), *moved.buffers())} == {"meta"}
    assert moved._cell_weight.device == torch.device("meta")
