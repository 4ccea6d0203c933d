"""The live runtime: the bus, clocks, sources, the nodes (sensor publishers,
controller, simulated valve), the recorder and recording session, the session
wiring and the operator display. Imports storage, schemas and processing, never
the command line."""
