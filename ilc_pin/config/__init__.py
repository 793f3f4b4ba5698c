"""Configuration: YAML in, validated and frozen sections out (plain data, no model code).

- `sections`: every config section, `load_config` / `parse_config`;
- `schema`: the small strict validator the sections are declared with;
- `safe_yaml`: YAML read with safe loading only (no duplicate keys, bounded depth and size);
- `overrides`: `--set path=value` edits applied before validation.

A robot's name or URDF path is only recorded here; it is resolved and checked where the
robot is loaded (`ilc_pin.model`).
"""
