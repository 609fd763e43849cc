"""The bundled world files: package data of `testbed.worlds` (this folder, mapped in pyproject.toml)."""
