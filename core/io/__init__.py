"""Every file reader and writer of Bluelight (I/O stays at the edges; the domain modules never open files)."""

from core.io.dataset import bundled_demo_path, bundled_demo_start, read_dataset, write_dataset
from core.io.engine import open_engine
from core.io.network import (
    bundled_network_path,
    load_london,
    load_network,
    open_network,
    read_csv_network,
    read_graphml,
    read_os_network,
    save_network,
)
from core.io.profiles import bundled_profile_path, read_profile

__all__ = [
    "bundled_demo_path",
    "bundled_demo_start",
    "bundled_network_path",
    "bundled_profile_path",
    "load_london",
    "load_network",
    "open_engine",
    "open_network",
    "read_csv_network",
    "read_dataset",
    "read_graphml",
    "read_os_network",
    "read_profile",
    "save_network",
    "write_dataset",
]
