"""Importers that bring published datasets into the store (recordings + catalog rows)."""
