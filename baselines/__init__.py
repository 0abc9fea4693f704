"""Scripted baselines acting on observations only: the paper's controllers and comparisons.

``make_controller(name, env, **params)`` builds one from the env's public ``layout`` and
``config``; :func:`rollout` runs any controller (or learned policy) through the one shared loop.
Names: ``sequential`` (eq. 5.2, constant gain), ``sequential-variable`` (variable gain, eq. 4.4),
``extended``, ``lattice`` and ``lattice-connect`` (beyond the paper; the last for
``protect="connectivity"``), ``dispersion`` (eq. 3.2 only), ``bishop``,
``zero``, ``random``.
"""

from baselines.bishop import BishopController
from baselines.connected import ConnectedLatticeController
from baselines.dispersion import DispersionController
from baselines.extended import ExtendedController
from baselines.lattice import LatticeController
from baselines.protocol import (
    Controller,
    ObservationController,
    controller_names,
    make_controller,
    velocities_to_actions,
)
from baselines.rollout import Rollout, rollout
from baselines.sequential import SequentialController, SequentialVariableController
from baselines.simple import RandomController, ZeroController

__all__ = [
    "BishopController",
    "ConnectedLatticeController",
    "Controller",
    "DispersionController",
    "ExtendedController",
    "LatticeController",
    "ObservationController",
    "RandomController",
    "Rollout",
    "SequentialController",
    "SequentialVariableController",
    "ZeroController",
    "controller_names",
    "make_controller",
    "rollout",
    "velocities_to_actions",
]
