"""Plug-ins for ado-gym defined outside the package: a model and a selector (docs/plugins.md)."""
