"""The HTTP routes: health and metrics, maps, planning."""
