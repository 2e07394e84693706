"""The compile helper of the QP layer: :mod:`aphi_base.cbuild` (the one shared by every package).

Re-exported here under the names the QP modules import (same functions, same cache, same flags).
"""
from aphi_base.cbuild import DEFAULT_CFLAGS, cache_dir, clear_cache, compile_shared_library, compiler

__all__ = ["DEFAULT_CFLAGS", "cache_dir", "clear_cache", "compile_shared_library", "compiler"]
