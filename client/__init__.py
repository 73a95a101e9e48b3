"""fusionnav clients: typed HTTP client, Zenoh robot link and the simulated diff-drive robot."""
