"""The browser viewer: static files (``static/``) served at ``/viewer``."""
