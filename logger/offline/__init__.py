"""Offline tools over recordings: replay, verify, view, capture imports (CAN,
GNSS) and simulated recordings made without the bus."""
