"""The HTTP planning service (FastAPI): ``create_app`` builds it."""

from .app import create_app

__all__ = ["create_app"]
