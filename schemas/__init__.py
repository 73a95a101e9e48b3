"""Pydantic v2 wire models shared by the fusionnav service and its clients."""
