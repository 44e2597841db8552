"""Reliability suite: many workers on one study, kills, damaged storages (see docs/workers.md)."""
