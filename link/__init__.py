"""The Zenoh transport shared by the service and the robots: the key space (``keys``), session
configuration (``config``) and payload encodings (``codec``)."""

from .codec import CodecError, decode, encode, twist_from_cdr, twist_to_cdr
from .config import ZenohSettings, build_config, free_tcp_port, open_session
from .keys import KeySpace

__all__ = [
    "CodecError",
    "KeySpace",
    "ZenohSettings",
    "build_config",
    "decode",
    "encode",
    "free_tcp_port",
    "open_session",
    "twist_from_cdr",
    "twist_to_cdr",
]
