"""Identification of the arm in the exoskeleton: the rigid bodies' inertial parameters, each
joint's friction and armature, from a session log or a simulated run (``docs/identification.md``).

>>> from aanexo.identify import base_parameters
>>> import aanexo
>>> base_parameters(aanexo.Model.paper()).rank
32
"""

from aanexo.identify.base import BaseParameters, base_parameters, parameter_names, regressor
from aanexo.identify.data import Preprocessing, Recording, Samples, load, load_all, preprocess
from aanexo.identify.errors import IdentifyError
from aanexo.identify.fit import is_physical, nearest_physical, pseudo_inertia
from aanexo.identify.identification import Identification, WorseThanPrior, identify

__all__ = [
    "BaseParameters",
    "Identification",
    "IdentifyError",
    "Preprocessing",
    "Recording",
    "Samples",
    "WorseThanPrior",
    "base_parameters",
    "identify",
    "is_physical",
    "load",
    "load_all",
    "nearest_physical",
    "parameter_names",
    "preprocess",
    "pseudo_inertia",
    "regressor",
]
