"""The state matrix of Eq. 58 assembled from its terms (``StateBasis.state_matrices``)."""
from __future__ import annotations

import functools
from pathlib import Path

from dataclasses import replace

import numpy as np
import pytest

import uqspline
from uqspline.physics.model import build_model, make_evaluator
from uqspline.physics.state_space import StateBasis, term_coefficients

RIGS = Path(__file__).parents[1] / "data" / "rigs"


@functools.cache
def _rigs():
    ref = uqspline.load_rig(RIGS / "dai2023.toml")
    real = ref.with_overrides({"model.formulation": "real"})
    return {"dai2023": ref, "dai2023 real": real,
            **{p.stem: uqspline.load_rig(p) for p in sorted(RIGS.glob("*.toml")) if p.stem != "dai2023"}}


@pytest.mark.parametrize("name", list(_rigs()))
def test_state_matrices_equal_the_sum_of_their_terms(name):
    """D = D0 + Σ_t c_t D_t exactly (the assembly works on the real and imaginary parts of the top
    rows apart), for random rows of every example rig, and each row alone gives the same bits."""
    model = build_model(_rigs()[name])
    basis = make_evaluator(model).elastic.basis(True)
    rng = np.random.default_rng(5)
    N, nc, nq = 40, len(model.couplings), len(model.rotor.cross_couplings)
    args = (rng.uniform(30.0, 700.0, N), rng.uniform(0, 50, (N, nc)), rng.uniform(0, 5, (N, nc)), rng.uniform(0, 10, N),
            rng.uniform(-1e4, 1e4, (N, nq)))
    D = basis.state_matrices(*args)
    plain = basis.constant + np.einsum("nt,tij->nij", term_coefficients(*args), basis.terms)
    if basis.support_matrices is not None:
        from uqspline.physics.state_space import support_coefficients

        plain = plain + np.einsum("nt,tij->nij", support_coefficients(basis.support_terms, args[0]), basis.support_matrices)
    np.testing.assert_array_equal(D, plain)
    for i in (0, 17):
        np.testing.assert_array_equal(basis.state_matrices(*(a[i:i + 1] for a in args))[0], D[i])


def test_a_term_that_changes_the_identity_rows_is_refused():
    n = 3
    constant = np.zeros((2 * n, 2 * n))
    constant[n:, :n] = np.eye(n)
    bad = np.zeros((1, 2 * n, 2 * n))
    bad[0, n, 0] = 1.0
    with pytest.raises(ValueError, match=r"rows \[I, 0\]"):
        StateBasis(constant, bad)


def test_stiffness_terms_enter_as_stiffness_changes():
    """A basis with unit stiffness projectors (the structural samples of a shared basis) gives the
    state matrix of K + Σ Δk_j P_j; a row with the wrong number of coefficients is refused."""
    model = build_model(_rigs()["dai2023"])
    system = make_evaluator(model).elastic
    red = system.reduced
    P = red.coupling_lateral[0] + 0.0
    basis = StateBasis.from_matrices(red, system.damper_reduced, system.cross_reduced, stiffness=(P,))
    nc, nq = len(model.couplings), len(model.rotor.cross_couplings)
    args = (np.array([300.0, 450.0]), np.full((2, nc), 3.0), np.full((2, nc), 0.2), np.array([1.0, 2.0]), np.zeros((2, nq)))
    dk = np.array([[0.0], [2.5e5]])
    D = basis.state_matrices(*args, dk=dk)
    stiffer = StateBasis.from_matrices(replace(red, stiffness=red.stiffness + 2.5e5 * P), system.damper_reduced,
                                       system.cross_reduced)
    plain = system.basis(True).state_matrices(*args)
    np.testing.assert_array_equal(D[0], plain[0])
    np.testing.assert_allclose(D[1], stiffer.state_matrices(*args)[1], rtol=1e-12, atol=1e-9 * np.abs(D[1]).max())
    with pytest.raises(ValueError, match="term coefficients per row"):
        system.basis(True).state_matrices(*args, dk=dk)
