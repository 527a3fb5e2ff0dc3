"""The parsers of the ``hphjax`` commands: argparse only, no JAX, no MuJoCo.

Each module has ``register(subparsers)``: it adds its commands' parsers and names their
implementation as ``"module:function"`` in ``set_defaults(run=..., flag_check=...)``;
`hphjax.cli.implementation` imports that module when the command runs. `hphjax.cli.PARSERS`
lists the modules in the order of ``hphjax --help``.
"""

from __future__ import annotations
