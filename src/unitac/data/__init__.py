"""Datasets: the Parquet + JSON format, atomic writing, the session manifest, loading, splits."""

from .format import KIND_CODES as KIND_CODES
from .format import KIND_NAMES as KIND_NAMES
from .format import SCHEMA_VERSION as SCHEMA_VERSION
from .format import EpisodeInfo as EpisodeInfo
from .format import episode_key as episode_key
from .frames import LabeledFrames as LabeledFrames
from .loader import Dataset as Dataset
from .loader import FrameArrays as FrameArrays
from .loader import episode_files as episode_files
from .loader import load_dataset as load_dataset
from .loader import load_datasets as load_datasets
from .loader import merge as merge
from .loader import read_dataset_json as read_dataset_json
from .manifest import Manifest as Manifest
from .writer import atomic_write_bytes as atomic_write_bytes
from .writer import atomic_write_json as atomic_write_json
from .writer import dataset_json as dataset_json
from .writer import write_dataset_json as write_dataset_json
from .writer import write_episode as write_episode
