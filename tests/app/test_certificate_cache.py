"""The cache of multibody certificates (hexalign.certificate_cache): a served certificate is the searched
one, its stored Lyapunov matrices prove the loop by a second route, a tampered or foreign entry is
re-checked away and replaced, and every field of the call is in the key."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign import certificate_cache
from hexalign.certification import MultibodyCell, switching_rate
from hexalign.synthesis.multibody_certificate import MultibodyProofs, certify_multibody, multibody_loop
from hexalign.synthesis.switching import SwitchingRate

DRIFT = 0.05


@pytest.fixture(scope="module")
def home(design, controller):
    """The whole cell's sampled loop at home with the design's first load (the period map's Jacobian)."""
    mb = MultibodyCell(design, controller)
    load = next(iter(mb.masses))
    return mb.parts(load, mb.cell.workpiece.home_pose, "at home")[0]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty cache folder, and a record of each certificate call: searched or read back."""
    monkeypatch.setenv("HEXALIGN_CACHE_DIR", str(tmp_path))
    calls: list[str] = []
    real = certificate_cache.prove_multibody

    def recorded(*args, proofs=None, **kwargs):
        try:
            out = real(*args, proofs=proofs, **kwargs)
        except Exception:
            calls.append("raised")            # the cache must take it as a refusal
            raise
        calls.append("searched" if proofs is None else "served" if out[0] is not None else "refused")
        return out

    monkeypatch.setattr(certificate_cache, "prove_multibody", recorded)
    return calls


def _robust(parts, design, steps=0):
    return dict(drift=DRIFT, grid=2, steps=steps, switching=switching_rate(design, DRIFT))


def _key(parts, design, **call):
    options = certificate_cache.CallOptions(
        call["drift"], None, call["grid"], call["steps"], call["switching"], False, parts.gains, parts.period,
        parts.plant_name, parts.plant_states, parts.delay, parts.prediction_horizon)
    return certificate_cache.call_key(parts.matrix(), options)


def _same(a, b):
    """Two certificates equal in every property but their wall time."""
    assert (a.kind, a.certified, a.verdict, a.claim, a.reason, a.solver_status) == \
        (b.kind, b.certified, b.verdict, b.claim, b.reason, b.solver_status)
    assert a.decay_rate == pytest.approx(b.decay_rate, rel=1e-12)
    np.testing.assert_allclose(a.vertex_spectral_radii, b.vertex_spectral_radii, rtol=1e-12)
    np.testing.assert_allclose(a.lmi_margins, b.lmi_margins, rtol=1e-9)
    assert a.p_min_eig == pytest.approx(b.p_min_eig, rel=1e-9)
    assert a.extra.keys() == b.extra.keys() and a.extra["vertex_rates"] == pytest.approx(b.extra["vertex_rates"])
    if "switching" in a.extra:
        sa, sb = a.extra["switching"], b.extra["switching"]
        assert (sa["kind"], sa["certified"], sa["text"]) == (sb["kind"], sb["certified"], sb["text"])
        assert sa["decay_rate"] == pytest.approx(sb["decay_rate"], rel=1e-9)


def test_a_served_certificate_is_the_searched_one_and_its_evidence_proves_the_loop(home, design, cache):
    """Searched once and stored; asked again, the certificate is read back (no search) with the same
    properties; and the stored P of every drift vertex proves decay at its stored rate on the loop matrix
    written out by hand (multibody_loop, the oracle of the period map's Jacobian), by plain eigenvalues."""
    call = _robust(home, design)
    fresh = certificate_cache.certify_multibody(home, **call)
    assert fresh.certified and fresh.extra["switching"]["certified"]
    again = certificate_cache.certify_multibody(home, **call)
    assert cache == ["searched", "served"]
    _same(again, fresh)
    _same(again, certify_multibody(home, **call))
    proofs = certificate_cache.load(_key(home, design, **call))
    assert len(proofs.functions) == 8
    s = proofs.scale
    for factors, p, rho in zip(vertex_factors(DRIFT), proofs.functions, proofs.rates):
        a = multibody_loop(home, home.gains.scaled(*factors)) * s[None, :] / s[:, None]
        d = 1 / np.sqrt(np.diag(p))
        assert np.linalg.eigvalsh(p * d[:, None] * d[None, :]).min() > 1e-9
        m = (a.T @ p @ a - rho**2 * p) * d[:, None] * d[None, :]
        assert np.linalg.eigvalsh((m + m.T) / 2).max() < 0
        assert rho < 1


def vertex_factors(delta):
    """The eight corners of the M, D, K box in the order of itertools.product((-1, 1), repeat=3)."""
    return [(1 + delta * i, 1 + delta * j, 1 + delta * k) for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]


@pytest.mark.parametrize("edit", ["vertex P", "switching P", "scale", "rates", "non-finite P"])
def test_tampered_evidence_is_rejected_recomputed_and_replaced(home, design, cache, edit):
    """A stored P made indefinite or infinite, a switching function spoiled, scales that are not powers of
    two, or rates below the loop's spectral radius: the re-check refuses the
    entry (no crash), the certificate is searched
    afresh (equal to the search) and the file holds valid evidence again."""
    call = _robust(home, design)
    fresh = certificate_cache.certify_multibody(home, **call)
    key = _key(home, design, **call)
    good = certificate_cache.load(key)
    functions, switching = list(good.functions), list(good.switching_functions)
    if edit == "vertex P":
        functions[3] = functions[3] - 2 * np.linalg.eigvalsh(functions[3]).max() * np.eye(functions[3].shape[0])
    if edit == "switching P":
        switching[-1] = switching[-1] * np.linspace(0.5, 2.0, switching[-1].shape[0])[:, None]
    if edit == "non-finite P":
        functions[0] = np.full_like(functions[0], np.inf)
    bad = dataclasses.replace(
        good, functions=tuple(functions), switching_functions=tuple(switching),
        scale=good.scale * 1.3 if edit == "scale" else good.scale,
        rates=tuple(0.5 * r for r in good.rates) if edit == "rates" else good.rates)
    certificate_cache.store(key, bad)
    again = certificate_cache.certify_multibody(home, **call)
    assert cache == ["searched", "refused", "searched"]
    _same(again, fresh)
    restored = certificate_cache.load(key)
    for p, q in zip(restored.functions + restored.switching_functions, good.functions + good.switching_functions):
        np.testing.assert_allclose(p, q, rtol=1e-9, atol=0)


def test_another_loops_evidence_is_not_served(home, design, cache):
    """The evidence of the loop with twice the admittance's stiffness, filed under the design's key, does
    not re-check on the design's loop: refused and searched afresh."""
    call = dict(drift=0.0, grid=1, steps=14, switching=None)
    stiffer = dataclasses.replace(home, gains=home.gains.scaled(1.0, 1.0, 2.0))
    certificate_cache.certify_multibody(stiffer, **call)
    foreign = certificate_cache.load(_key(stiffer, design, **call))
    certificate_cache.store(_key(home, design, **call), foreign)
    served = certificate_cache.certify_multibody(home, **call)
    assert cache == ["searched", "refused", "searched"]
    _same(served, certify_multibody(home, **call))


def test_a_yes_no_answer_is_not_served_as_the_tightest_rate(home, design, cache):
    """steps is in the key: the first rate that passes (steps=0) is a valid proof but not the bisected
    rate, so a call asking for the bisection searches it instead of reading the yes/no entry."""
    quick = certificate_cache.certify_multibody(home, 0.0, grid=1, steps=0)
    tight = certificate_cache.certify_multibody(home, 0.0, grid=1, steps=14)
    assert cache == ["searched", "searched"]
    assert tight.decay_rate < quick.decay_rate
    _same(tight, certify_multibody(home, 0.0, grid=1, steps=14))


def test_corrupt_and_foreign_files_are_ignored(home, design, cache, tmp_path):
    """Garbage, an empty file and another schema's file under the key: no crash, searched afresh."""
    call = dict(drift=0.0, grid=1, steps=0, switching=None)
    key = _key(home, design, **call)
    folder = tmp_path / "certificates"
    folder.mkdir()
    for content in (b"not an npz", b""):
        (folder / f"{key}.npz").write_bytes(content)
        assert certificate_cache.certify_multibody(home, **call).certified
    whole = (folder / f"{key}.npz").read_bytes()        # a real entry now, truncated or with one bit flipped
    flipped = bytearray(whole)
    flipped[len(whole) // 3] ^= 0x10
    for content in (whole[:-10], bytes(flipped)):
        (folder / f"{key}.npz").write_bytes(content)
        assert certificate_cache.certify_multibody(home, **call).certified
    good = certificate_cache.load(key)
    np.savez(folder / f"{key}.npz", scale=good.scale, functions=np.array(good.functions),
             switching_functions=np.zeros((0, 1, 1)), header=np.array('{"schema": "other/1", "key": "%s"}' % key))
    assert certificate_cache.load(key) is None
    assert certificate_cache.certify_multibody(home, **call).certified
    assert cache == ["searched", "searched", "searched", "searched", "searched"]


def test_every_field_of_a_call_is_in_the_key(home):
    """Each field of CallOptions (listed from the dataclass, so a field added later is in this test) and
    the loop matrix change the key."""
    base = certificate_cache.CallOptions(DRIFT, None, 2, 0, SwitchingRate(0.1, 400.0, 2), False, home.gains,
                                         home.period, home.plant_name, home.plant_states, 0, None)
    other = {"drift": 0.1, "kind": "robust", "grid": 3, "steps": 14, "switching": SwitchingRate(0.1, 200.0, 2),
             "require_switching": True, "gains": home.gains.scaled(1.0, 1.1, 1.0), "period": 2 * home.period,
             "plant_name": "rigid-drive", "plant_states": home.plant_states + 1, "delay": 1,
             "prediction_horizon": 2}
    names = [f.name for f in dataclasses.fields(certificate_cache.CallOptions)]
    assert sorted(names) == sorted(other)
    a = home.matrix()
    keys = {certificate_cache.call_key(a, base)}
    for name in names:
        keys.add(certificate_cache.call_key(a, dataclasses.replace(base, **{name: other[name]})))
    b = a.copy()
    b[0, 0] = np.nextafter(b[0, 0], 2.0)
    keys.add(certificate_cache.call_key(b, base))
    assert len(keys) == len(names) + 2


def test_a_stored_mu_is_re_checked_as_a_bound_of_every_pair(home, design, cache):
    """The dwell-time claim's mu, re-checked by Cholesky factorisations with their rounding bounds, holds
    for the stored functions; a mu just below the largest generalised eigenvalue (scipy's eigh of the
    pencil, another route) does not."""
    import scipy.linalg as sla

    from hexalign.synthesis.switching import bounded_by, mode_change

    call = _robust(home, design)
    certificate_cache.certify_multibody(home, **call)
    proofs = certificate_cache.load(_key(home, design, **call))
    assert proofs.switching["kind"] == "average dwell time"
    ps = list(proofs.switching_functions)
    largest = max(float(sla.eigh(pj, pi, eigvals_only=True)[-1])
                  for i, pi in enumerate(ps) for j, pj in enumerate(ps) if i != j)
    assert bounded_by(proofs.switching["mu"], ps) and bounded_by(mode_change(ps), ps)
    assert not bounded_by(largest * (1 - 1e-6), ps)


def test_the_folder_is_kept_under_its_limit_least_recently_used_first(tmp_path, monkeypatch):
    """Five 1000-byte files, modified at t = 1..5 s: under a 2500-byte limit the three oldest go and the
    two newest stay; a limit that is not a positive number leaves the default."""
    import os

    from hexalign.cache_files import prune_oldest, size_limit

    for i in range(5):
        path = tmp_path / f"{i}.npz"
        path.write_bytes(b"x" * 1000)
        os.utime(path, (i + 1.0, i + 1.0))
    (tmp_path / "other.json").write_bytes(b"y" * 5000)          # not the pattern's: never counted or removed
    prune_oldest(tmp_path, 2500, "*.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["3.npz", "4.npz", "other.json"]
    monkeypatch.setenv("HX_TEST_LIMIT", "-3")
    assert size_limit("HX_TEST_LIMIT", 7) == 7 * 2 ** 20
    monkeypatch.setenv("HX_TEST_LIMIT", "0.5")
    assert size_limit("HX_TEST_LIMIT", 7) == 2 ** 19


def test_what_is_reported_is_computed_now_not_read_from_the_store(home, design, cache):
    """A switching claim stored with another text and rate: the evidence still proves the loop, so it is
    served, but what the certificate reports (the spectral radii, which are not stored, and the switching
    claim's text and rates) is the loop's and the re-checked numbers', equal to a fresh search's."""
    call = _robust(home, design)
    fresh = certificate_cache.certify_multibody(home, **call)
    key = _key(home, design, **call)
    good = certificate_cache.load(key)
    claim = dict(good.switching, text="switching: TAMPERED", decay_rate=0.5 * good.switching["decay_rate"])
    certificate_cache.store(key, dataclasses.replace(good, switching=claim))
    served = certificate_cache.certify_multibody(home, **call)
    assert cache[-1] in ("served", "searched")
    _same(served, fresh)
    assert "TAMPERED" not in served.claim
    assert served.extra["grid_spectral_radius"] == pytest.approx(fresh.extra["grid_spectral_radius"], rel=1e-12)


def test_a_change_of_coordinates_that_would_round_is_no_proof():
    """The similarity diag(1/s) A diag(s) by powers of two is exact unless an entry leaves the normal range:
    1e-300 scaled by 2^-30 is subnormal (rounded), 4 scaled by 2^1023 overflows; both are refused (a proof in
    those coordinates would be one of another matrix, as a stored scale of 2^-1074 made A = 0.3 ones(10, 10),
    spectral radius 3, all zeros). In range, the result is a * s_j / s_i to the bit."""
    from hexalign.synthesis.multibody_certificate import _similar

    a = np.array([[0.5, 1e-300], [3.0, 0.25]])
    assert _similar(a, np.array([1.0, 2.0 ** -30])) is None
    assert _similar(np.array([[0.5, 4.0], [3.0, 0.25]]), np.array([1.0, 2.0 ** 1023])) is None
    s = np.array([2.0 ** -3, 2.0 ** 7])
    np.testing.assert_array_equal(_similar(a, s), a * s[None, :] / s[:, None])
    attack = np.full((10, 10), 0.3)
    np.testing.assert_array_equal(_similar(attack, np.full(10, 2.0 ** -1074)), attack)   # uniform: A itself
