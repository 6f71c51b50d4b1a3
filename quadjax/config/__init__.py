"""Config records, presets, key paths, files and the translators of older files (the edge)."""
