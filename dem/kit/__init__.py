"""The persistence and run kit: one atomic writer, one JSON-lines journal, a folder lock,
provenance records, logging and progress bars, the JSON sanitiser, the compilation note.

Every output of jackdem goes through these (DESIGN.md, "Persistence: one kit"). They are
not DEM: they live in a room of their own so that ``jackdem.dem`` holds the engines. The
old names (``jackdem.dem.log``, ``jackdem.dem.atomic``, ...) are the same modules.
"""
