"""fusionnav service: HTTP planning API, Zenoh control loop and the pure algorithms in
``service.core``."""
