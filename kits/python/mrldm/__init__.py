"""The mrldm wire contract for Python hosts (see wire/README.md).

The ctypes structures mirror wire/src/lib.rs field for field (explicit
``reserved`` padding included); ``layout()`` lists their sizes and offsets,
which a Rust test compares with the Rust layout. ``Host`` connects to
``mrldm serve`` under a prefix and steps with a deadline.

What a Python host over the ``iceoryx2`` package needs, and ``Host`` does:

- every ctypes class has a ``type_name()`` staticmethod returning the
  contract's type name (iceoryx2 matches services by it);
- the snapshot publisher uses the ``PowerOfTwo`` allocation strategy, so a
  snapshot with more agents than ``max_agents`` is still sent (a ``Static``
  publisher refuses a larger slice);
- samples are filled and read with raw copies (``ctypes.memmove`` through
  ``payload_ptr`` and ``user_header_ptr``), not one Python object per field;
- the node's signal handling is ``Disabled``: iceoryx2 does not take over
  SIGINT/SIGTERM, so Python's own ``KeyboardInterrupt`` keeps working;
- dead nodes of crashed processes are cleaned up on connect (a service admits
  four hosts, live or dead-but-not-cleaned-up);
- ``close()`` (or leaving a ``with`` block) drops the ports and the node and,
  when no other process uses the prefix any more, removes the prefix's last
  shared-memory file (``/dev/shm/<prefix>_<hex>_node.<version>.global_mgmt``),
  which iceoryx2 keeps for as long as any process might come back. A
  ``Host`` that is garbage collected, or still open when the interpreter
  exits, is closed then (a finalizer; see ``Host.close``);
- a prefix admits four hosts: the fifth gets ``TooManyPeers``, with what to
  do, rather than iceoryx2's raw error.
"""

import importlib.metadata

from .host import Agents, Host, TooManyPeers, cleanup_prefix, release_prefix
from .peer import Peer
from .wire import *  # noqa: F403 (the contract, re-exported)
from .wire import __all__ as _wire_all

# The release's version (the workspace's, as `mrldm --version` says it).
__version__ = importlib.metadata.version("mrldm")

__all__ = ["Agents", "Host", "Peer", "TooManyPeers", "cleanup_prefix", "release_prefix", *_wire_all]
