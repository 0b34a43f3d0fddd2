"""The store layer: the cruise store, its layout (every path), stage records, locks and atomic writes."""
from . import layout
from .atomic import atomic_directory, atomic_output, atomic_write_text
from .hierarchy import consolidate
from .cruise import POINT_CHUNK, CruiseStore, empty_manifest
from .lock import StoreLock
from .records import (has_pings, is_done, processed_dives, read_product_record, read_record, records_snapshot,
                      section_states, write_product_record, write_record)

__all__ = ["layout", "atomic_directory", "atomic_output", "atomic_write_text", "consolidate", "POINT_CHUNK", "CruiseStore", "empty_manifest", "StoreLock",
           "has_pings", "is_done", "processed_dives", "read_product_record", "read_record", "records_snapshot",
           "section_states", "write_product_record", "write_record"]
