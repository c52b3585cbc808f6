"""Per-parameter-point measures on one interface (``base.Measure``), the registry of those a sweep writes
(``registry``), and the basin-radius brackets of ray sampling (``basin``)."""
