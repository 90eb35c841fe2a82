"""Stability and quantization-error analysis of the linear discrete model
(Colonnese & Okamura, Sections III-V).

Typical use::

    import hapticrig as hr
    from hapticrig.analysis import classify, stiffest, uncoupled_k_max

    model = hr.load_model("example")
    uncoupled_k_max(model, B=5.26, f0=50.0, n=3)      # ~1062 N/m
    stiffest(model, grid="paper").regions["B2"]        # Table I: ~1892 N/m
"""

from __future__ import annotations

from .accuracy import EffectiveImpedance, effective_impedance
from .batch import ClassificationArrays, classify, classify_many, uncoupled_k_max_many
from .boundaries import (
    BoundaryCurves,
    boundary_curves,
    plot_boundaries,
    plot_region_envelope,
    region_envelope,
)
from .certified import CertifiedOptimum, certified_optimum
from .errors import BoundaryPrecisionError, NumericalPrecisionWarning
from .passivity import (
    PassivityResult,
    passivity_damping_coefficient,
    passivity_function,
    passivity_k_interval,
    passivity_required_damping,
    sampled_data_passive,
)
from .plant import (
    DiscretePlant,
    HumanImpedance,
    PlantElements,
    condition_notes,
    device_plant,
    plant_elements,
    zoh_plant,
)
from .quantization import (
    BAF_CONVENTIONS,
    L1Norm,
    LimitCyclePrediction,
    baf_attenuation,
    coulomb_equivalent_damping,
    describing_function,
    l1_norm,
    malicious_k_max,
    no_malicious_limit_cycles,
    no_uncoupled_limit_cycles,
    predict_limit_cycle,
    quantization_error_passive,
    quantization_passive_k_max,
    uncoupled_lc_k_max,
)
from .regions import REGION_NAMES, Classification, RegionSets, parse_region, region_sets
from .search import (
    PAPER_GRID,
    RegionOptimum,
    SearchGrid,
    SearchOptions,
    StiffestResult,
    batched_uncoupled_k_max,
    stiffest,
)
from .stability import (
    CharacteristicPolynomials,
    LawStability,
    StabilityResult,
    StabilityTolerances,
    characteristic_polynomials,
    coupled_k_max,
    coupled_stability,
    law_stability,
    stable_k_intervals,
    uncoupled_k_max,
    uncoupled_stability,
)
from .transfer_function import LTIQ, SpringDamperQ, lti_q, spring_damper_q

__all__ = [
    "BAF_CONVENTIONS",
    "LTIQ",
    "PAPER_GRID",
    "REGION_NAMES",
    "BoundaryCurves",
    "CertifiedOptimum",
    "CharacteristicPolynomials",
    "ClassificationArrays",
    "BoundaryPrecisionError",
    "Classification",
    "DiscretePlant",
    "EffectiveImpedance",
    "HumanImpedance",
    "L1Norm",
    "LawStability",
    "LimitCyclePrediction",
    "NumericalPrecisionWarning",
    "PassivityResult",
    "PlantElements",
    "RegionOptimum",
    "RegionSets",
    "SearchGrid",
    "SearchOptions",
    "SpringDamperQ",
    "StabilityResult",
    "StabilityTolerances",
    "StiffestResult",
    "baf_attenuation",
    "batched_uncoupled_k_max",
    "boundary_curves",
    "certified_optimum",
    "characteristic_polynomials",
    "classify",
    "classify_many",
    "condition_notes",
    "coulomb_equivalent_damping",
    "coupled_k_max",
    "coupled_stability",
    "describing_function",
    "device_plant",
    "effective_impedance",
    "l1_norm",
    "law_stability",
    "lti_q",
    "malicious_k_max",
    "no_malicious_limit_cycles",
    "no_uncoupled_limit_cycles",
    "parse_region",
    "passivity_damping_coefficient",
    "passivity_function",
    "passivity_k_interval",
    "passivity_required_damping",
    "plant_elements",
    "plot_boundaries",
    "plot_region_envelope",
    "predict_limit_cycle",
    "quantization_error_passive",
    "quantization_passive_k_max",
    "region_envelope",
    "region_sets",
    "sampled_data_passive",
    "spring_damper_q",
    "stable_k_intervals",
    "stiffest",
    "uncoupled_k_max",
    "uncoupled_k_max_many",
    "uncoupled_lc_k_max",
    "uncoupled_stability",
    "zoh_plant",
]
