"""Dataset I/O (DESIGN.md §3): the inputs and outputs of Algorithm 1 as robomimic-layout HDF5."""

from spartn.data.hdf5 import DatasetWriter, demo_names, load_demos, read_meta, write_demos
from spartn.data.schema import CameraInfo, DatasetError, DatasetMeta, Demo, StaleArtefactError, demo_key
from spartn.data.validate import validate

__all__ = [
    "CameraInfo",
    "DatasetError",
    "DatasetMeta",
    "DatasetWriter",
    "Demo",
    "StaleArtefactError",
    "demo_key",
    "demo_names",
    "load_demos",
    "read_meta",
    "validate",
    "write_demos",
]
