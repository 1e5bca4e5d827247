"""cobra-twin: digital twin and data-replay analysis platform for the COBRA snake robot."""

import os as _os

# Arrow's C++ default memory pool, chosen once, when pyarrow first allocates (pandas imports
# pyarrow): the system allocator rather than Arrow's bundled mimalloc. Parquet reads and writes
# allocate inside Arrow's C++ code from that pool whatever ``pyarrow.set_memory_pool`` says, and
# mimalloc kept what they freed resident: after a report drawn from a 5-minute trial's folder,
# 44 MB in mimalloc's arena (12 MB after one read of 13 columns of 30 000 rows), growing with the
# trial; through malloc it is handed back by ``pipeline.memory.release_freed``. A value the user
# set is kept.
_os.environ.setdefault("ARROW_DEFAULT_MEMORY_POOL", "system")

__version__ = "0.1.0"
