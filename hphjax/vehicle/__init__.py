"""The vehicle layer: what a helicopter is, before any model is built from it. The schema
dataclasses, their validation and loading from TOML presets and files (`config`), the
airfoil polar tables (`polars`; the tables themselves ship as package data in
``hphjax/data/polars``, the presets in ``hphjax/presets``), the table of design parameters
that sweeps and tuning address by name (`params`) and the library's input error
(`errors`). Imports nothing else of hphjax."""
