"""Damaged and hostile inputs pickeval withstands: one module per threat, its docstring the guarantee."""
