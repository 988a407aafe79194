"""Identification: OKID, ERA, modal extraction, payload least squares, ``identify``."""
from payload_id.identification.era import EraResult, era, hankel, select_order
from payload_id.identification.estimate import (
    ERROR,
    OK,
    WARN,
    Estimate,
    IdentificationError,
)
from payload_id.identification.modal import ModalEstimate, extract_modes, modal_phase_collinearity
from payload_id.identification.okid import OkidResult, okid, system_markov
from payload_id.identification.payload import PayloadFit, mode_consistency, payload_equations, solve_payload
from payload_id.identification.pipeline import METHODS, IdentifierConfig, Window, identify

__all__ = ["EraResult", "era", "hankel", "select_order", "ERROR", "OK", "WARN", "Estimate",
           "IdentificationError", "ModalEstimate", "extract_modes", "modal_phase_collinearity",
           "OkidResult", "okid", "system_markov", "PayloadFit", "mode_consistency",
           "payload_equations",
           "solve_payload", "METHODS", "IdentifierConfig", "Window", "identify"]
