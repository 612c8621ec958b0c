"""Bundled device packs, cell files and the JSON Schemas of every eGRAP file (data only)."""
