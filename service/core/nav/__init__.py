"""The fusion navigator's parts: typed states and reasons (:mod:`.codes`), the obstacle-stream
freshness rule (:mod:`.sensing`) and the intervention counters (:mod:`.interventions`)."""
