"""The external loads on the vehicle at one state: the one assembly every path uses.

Blade-element aerodynamics (`hphjax.model.aero.aero_loads`: BEMT per element, thesis
sec. 2.3; with the ground-effect factor of `hphjax.model.aero.ground`) and, where
``ground.enabled``, the smooth ground contact (`hphjax.model.ground_contact.ground_loads`),
as MuJoCo ``xfrc_applied`` rows (nbody, 6): world-frame force (N) and moment (N m) at each
body's centre of mass. With ``aero.inflow = "pitt_peters"`` the elements see the
dynamic-inflow state ``nu`` (per rotor) and the state after one step of its ODE
(`hphjax.model.aero.inflow_dynamic.update`) comes back in the outputs as ``inflow_state``.

Used by the simulator's step (`hphjax.model.rollout.Simulator.loads`), the human
powerplant's step (`hphjax.model.powerplant.rider_step`, which keeps the aero and ground parts
apart for its energy accounts) and the hover trim's force balance
(`hphjax.model.hover`, with the steady inflow).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Protocol

import jax
import jax.numpy as jnp

from hphjax.model import aero, ground_contact
from hphjax.model.aero import inflow_dynamic

if TYPE_CHECKING:
    from hphjax.model._mjx import mjx
    from hphjax.model.aero.bemt import AeroOptions, ElementProps
    from hphjax.model.ground_contact import GroundContact
    from hphjax.model.model import Index
    from hphjax.vehicle.schema import Vehicle


class LoadsSimulator(Protocol):
    # the members of `hphjax.model.rollout.Simulator` the assembly reads
    @property
    def index(self) -> Index: ...

    @property
    def opts(self) -> AeroOptions: ...

    @property
    def ground(self) -> GroundContact | None: ...

    @property
    def vehicle(self) -> Vehicle: ...

    @property
    def dt(self) -> float: ...


def external_loads(sim: LoadsSimulator, mx: mjx.Model, props: ElementProps,
                   inflow: jax.Array | None, d: mjx.Data
                   ) -> tuple[jax.Array, jax.Array | None, dict[str, jax.Array]]:
    """Aero and ground loads at a state whose position and velocity stages are computed.

    ``inflow``: (nr,) the dynamic-inflow state (``pitt_peters``; None: zero), ignored for
    the other inflow models. Returns (aero xfrc (nbody, 6), ground xfrc (nbody, 6) or None
    where the ground is off, outputs): the aero diagnostics (`hphjax.model.aero.aero_loads`),
    ``ground_*`` entries when the ground is on and, with ``pitt_peters``, ``inflow_state``
    (nr,), the inflow after this step.
    """
    idx = sim.index
    dyn = sim.opts.inflow == "pitt_peters"
    if dyn:
        nu = inflow if inflow is not None else jnp.zeros(idx.n_rotors, d.qvel.dtype)
        props = dataclasses.replace(props, inflow_state=nu[idx.el_rotor])
    xa, out = aero.aero_loads(mx, idx, props, sim.opts, d, sim.vehicle.env.ground_z)
    xg = None
    assert sim.ground is not None, "the simulator's ground is set (Simulator.__post_init__)"
    if sim.ground.enabled:
        xg, gout = ground_contact.ground_loads(mx, sim.ground, d)
        out = {**out, **gout}
    if dyn:
        radius = jnp.asarray(idx.radius, d.qvel.dtype)
        out["inflow_state"] = inflow_dynamic.update(nu, out["inflow_thrust"], out["rotor_vc"],
                                                    sim.opts.rho, radius, sim.dt)
    return xa, xg, out
