"""Trial bags on disk: a crash-tolerant rosbag2 writer and the recovery of a killed bag.

Roles: `writer` (TrialBagWriter, flush policy), `reindex` (recovery of a killed bag),
`snapshots` (trial metadata and parameter snapshots, merged into custom_data).
Format and crash behaviour: docs/design/bagio.md.
"""

from .reindex import reindex_bag
from .snapshots import (
    CUSTOM_PARAMETERS,
    CUSTOM_TRIAL,
    METADATA_TOPIC,
    PARAMETERS_TOPIC,
    merge_parameter_snapshots,
)
from .writer import (
    BAG_VERSION,
    STORAGE_ID,
    STORAGE_IDS,
    STRING_TYPE,
    BagError,
    FlushPolicy,
    TrialBagWriter,
    fresh_bag_path,
    jazzy_typestore,
    qos,
)

__all__ = [
    "BAG_VERSION", "STORAGE_ID", "STORAGE_IDS", "STRING_TYPE", "CUSTOM_TRIAL", "CUSTOM_PARAMETERS",
    "METADATA_TOPIC", "PARAMETERS_TOPIC", "BagError", "FlushPolicy", "TrialBagWriter",
    "fresh_bag_path", "qos", "jazzy_typestore", "reindex_bag", "merge_parameter_snapshots",
]
