"""Uncertainty quantification: polynomial chaos expansions and Sobol' indices.

Public API
----------
Fitting     : fit_pce, select_degree, load_pce, PCE, ErrorReport, DegreeSelection
Sensitivity : GeneralizedIndices, generalized_indices, partial_variances, sobol_indices
Basis       : total_degree_indices, legendre_table, evaluate_basis, n_terms

The UQ layer imports the physics, never the reverse.
"""

from .basis import evaluate_basis, legendre_table, n_terms, to_reference, total_degree_indices
from .pce import PCE, DegreeSelection, ErrorReport, fit_pce, load_pce, select_degree
from .sensitivity import (
    GeneralizedIndices,
    PartialVariances,
    generalized_indices,
    partial_variances,
    sobol_indices,
)

__all__ = [
    "PCE", "DegreeSelection", "ErrorReport", "fit_pce", "load_pce", "select_degree",
    "GeneralizedIndices", "PartialVariances", "generalized_indices", "partial_variances",
    "sobol_indices", "evaluate_basis", "legendre_table", "n_terms", "to_reference",
    "total_degree_indices",
]
