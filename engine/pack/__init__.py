"""Device packs: YAML read with positions, shape (JSON Schema) and meaning checks, the typed pack."""
