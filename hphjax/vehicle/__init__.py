"""The vehicle layer: what a helicopter is, before any model is built from it. The schema
dataclasses (`schema`), their validation (`validation`, on the checks and limits of `checks`
and the geometry interpolation of `interpolation`), quantities derived from a vehicle
(`derived`: rotor speeds, mounts, element radii, design-point inflow), the rotor-speed unit
conversions (`units`: RPM <-> rad/s), loading from TOML presets and files with overrides
(`config`), the parsing of ``NAME=VALUE`` text (`assignments`: ``--set``, ``--bounds``, grid
axes, typed field overrides), the airfoil polar tables (`polars`; the tables ship as package
data in ``hphjax/data/polars``, the presets in ``hphjax/presets``), the table of design
parameters that sweeps and tuning address by name (`params`) and the library's input error
(`errors`). Imports nothing else of hphjax."""
