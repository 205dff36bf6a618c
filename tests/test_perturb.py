"""Perturbations of the physics and the robot (config.perturbations, sim.perturb): their
parsing, the job table, and that each reaches what it should."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from mujoco import mjx

from mjx_landing.campaign import jobs as jobs_lib
from mjx_landing.campaign import spec as spec_lib
from mjx_landing.config import perturbations as pert_lib
from mjx_landing.control import controller as ctl
from mjx_landing.control import wbc
from mjx_landing.errors import InvalidConfig
from mjx_landing.plant.robot import RobotIndex, measure_mujoco
from mjx_landing.sim import perturb, rollout
from mjx_landing.sim.walk import WalkSetup

BASE = {
    "name": "p", "seed": 3, "terrains": 2, "variants": ["FF", "FF+HAC"],
    "experiments": [{"name": "exp1", "terrain": "exp1"}],
}  # fmt: skip


@pytest.mark.parametrize(
    "raw, words",
    [
        ([{"name": "a", "ground_friction": 0.01}], "ground_friction must be a number within"),
        ([{"name": "a", "friction": 0.5}], "unknown field 'friction'"),
        ([{"name": "a", "solimp_dmin": 0.9, "solimp_dmax": 0.8}], "must not exceed"),
        ([{"name": "a"}, {"name": "a", "mass_error": 0.1}], "listed twice"),
        ([{"ground_friction": 0.5}], "needs a name"),
        ([{"name": "nominal", "mass_error": 0.1}], "changes nothing"),
        ([], "non-empty list"),
        (["mu0.4"], "must be a table"),
    ],
)
def test_bad_perturbations_are_refused(raw, words):
    with pytest.raises(InvalidConfig, match=words):
        spec_lib.SweepSpec.from_dict({**BASE, "perturbations": raw})


def test_the_nominal_comes_first_and_the_jobs_carry_the_values():
    s = spec_lib.SweepSpec.from_dict(
        {**BASE, "perturbations": [{"name": "mu0.4", "ground_friction": 0.4}]}
    )
    assert [p.name for p in s.perturbations] == ["nominal", "mu0.4"]
    assert spec_lib.SweepSpec.from_dict(s.to_dict()) == s
    j = jobs_lib.expand(s)
    assert list(j.columns) == list(jobs_lib.JOB_COLUMNS) + list(pert_lib.COLUMNS)
    assert len(j) == 2 * 2 * 2  # terrains x variants x perturbations
    mu = j.groupby("perturbation")["pert_ground_friction"].first()
    assert mu["mu0.4"] == 0.4 and math.isnan(mu["nominal"])
    # Without perturbations the job table is the one it always was.
    plain = jobs_lib.expand(spec_lib.SweepSpec.from_dict(BASE))
    assert list(plain.columns) == list(jobs_lib.JOB_COLUMNS)
    assert s.fingerprint != spec_lib.SweepSpec.from_dict(BASE).fingerprint


def _rows(**cols):
    n = len(next(iter(cols.values())))
    base = {f"pert_{k}": [math.nan] * n for k in pert_lib.FIELDS}
    base.update({f"pert_{k}": v for k, v in cols.items()})
    return pd.DataFrame({"seed": [3] * n, "trial": list(range(n)), **base})


@pytest.fixture(scope="module")
def setup():
    return WalkSetup.create("FF", 1)


@pytest.fixture(scope="module")
def measured(setup):
    """(model, state after the position and velocity stages, RobotState) at `home` with
    random joint speeds, for any model of the same structure: one compile."""
    from mjx_landing.plant.robot import measure_mjx

    m_c = setup.m_c
    dc = rollout.initial_data(m_c)
    dc.qvel[:] = np.random.default_rng(0).normal(0, 0.3, m_c.nv)
    d0 = mjx.put_data(m_c, dc)

    @jax.jit
    def f(m):
        d = rollout.pre_control(m, d0)
        return d, measure_mjx(m, d, setup.idx)

    return f


def test_two_ground_frictions_give_two_contact_friction_limits(setup):
    """A batch with two friction values: MJX's contact list (what the constraint solver
    bounds the contact forces with) holds each rollout's own coefficient."""
    m_c = setup.m_c
    mx = mjx.put_model(m_c)
    fields = perturb.batch_fields(mx, setup.idx, _rows(ground_friction=[0.5, 1.1]), 2)
    axes = jax.tree_util.tree_map(lambda _: None, mx).tree_replace(dict.fromkeys(fields, 0))
    mx_b = mx.tree_replace(fields)
    d = mjx.put_data(m_c, rollout.initial_data(m_c))  # standing: the soles touch
    # Collision (the position stage) fills each contact's friction from the model.
    out = jax.jit(jax.vmap(lambda m: mjx.fwd_position(m, d), in_axes=(axes,)))(mx_b)
    c = out._impl.contact
    touching = np.asarray(c.dist[0]) < 0
    assert touching.sum() >= 4
    mu = np.asarray(c.friction)[:, touching, 0]
    np.testing.assert_allclose(mu[0], 0.5, rtol=1e-6)
    np.testing.assert_allclose(mu[1], 1.1, rtol=1e-6)
    # The nominal rows keep the model's fields untouched.
    nom = perturb.batch_fields(mx, setup.idx, _rows(ground_friction=[math.nan]), 1)
    for k, v in nom.items():
        np.testing.assert_array_equal(np.asarray(v[0]), np.asarray(getattr(mx, k)), err_msg=k)


def test_mass_error_scales_the_plant_and_the_controller_keeps_its_model(setup, measured):
    """With every mass x 1.1 the plant's M - armature and bias forces are 1.1 times the
    model's; the controller's view divides them back."""
    mx = mjx.put_model(setup.m_c)
    fields = perturb.batch_fields(mx, setup.idx, _rows(mass_error=[0.1]), 1)
    heavy = mx.tree_replace({k: v[0] for k, v in fields.items()})
    _, rs_nom = measured(mx)
    d_heavy, rs_heavy = measured(heavy)
    p = _nominal_perturb(mass_scale=1.1)
    view = perturb.controller_view(rs_heavy, heavy, d_heavy, p, 0.001)
    scale = max(1.0, float(np.abs(np.asarray(rs_nom.M)).max()))
    np.testing.assert_allclose(np.asarray(view.M), np.asarray(rs_nom.M), atol=1e-5 * scale)
    np.testing.assert_allclose(np.asarray(view.h), np.asarray(rs_nom.h), atol=1e-3)
    assert not np.allclose(np.asarray(rs_heavy.h), np.asarray(rs_nom.h), atol=1e-2)


def _nominal_perturb(**kw):
    vals = perturb.nominal_params()._asdict() | kw
    return ctl.Perturb(**{k: jnp.asarray(v, jnp.float32) for k, v in vals.items()})


def test_sensor_noise_and_bias_reach_only_what_the_controller_reads(setup, measured):
    mx = mjx.put_model(setup.m_c)
    d, rs = measured(mx)
    same = perturb.controller_view(rs, mx, d, _nominal_perturb(), 0.001)
    for name in ("M", "h", "ft_force", "ft_torque", "angmom"):
        np.testing.assert_allclose(np.asarray(getattr(same, name)),
                                   np.asarray(getattr(rs, name)), rtol=1e-6, atol=1e-6)  # fmt: skip
    biased = perturb.controller_view(rs, mx, d, _nominal_perturb(ft_bias_n=20.0), 0.001)
    np.testing.assert_allclose(np.asarray(biased.ft_force - rs.ft_force)[:, 2], 20.0, rtol=1e-5)
    noisy = [
        perturb.controller_view(rs, mx, d, _nominal_perturb(ft_noise_n=10.0, noise_seed=s), 0.001)
        for s in (1.0, 1.0, 2.0)
    ]
    n0, n1, n2 = (np.asarray(v.ft_force - rs.ft_force) for v in noisy)
    np.testing.assert_array_equal(n0, n1)  # one stream per (seed, trial)
    assert not np.allclose(n0, n2) and 1.0 < np.abs(n0).max() < 60.0


def test_com_error_is_the_torso_weight_torque(setup, measured):
    m_c = setup.m_c
    mx = mjx.put_model(m_c)
    d, _ = measured(mx)
    zero = perturb.torso_wrench(mx, d, setup.idx, _nominal_perturb())
    assert not np.asarray(zero).any()
    w = np.asarray(perturb.torso_wrench(mx, d, setup.idx, _nominal_perturb(com_error_m=0.03)))
    torso = setup.idx.trunk_body[1]
    weight = m_c.body_mass[torso] * 9.81
    assert np.count_nonzero(np.abs(w).sum(axis=1)) == 1
    # Ahead (+x) of the modelled CoM, the weight pitches the torso forward (+y torque).
    assert w[torso, 4] == pytest.approx(0.03 * weight, rel=0.02)


def test_qp_friction_scale_narrows_the_pyramids(setup):
    m_c = setup.m_c
    rs = measure_mujoco(m_c, rollout.initial_data(m_c), RobotIndex.from_model(m_c))
    rs = jax.tree_util.tree_map(jnp.asarray, rs)
    U1, _ = wbc.contact_maps(setup.wcfg, rs)
    U2, _ = wbc.contact_maps(setup.wcfg, rs, jnp.asarray(0.5))
    # Edge n + mu t1 in the sole frame: its tangential part halves.
    t1 = np.asarray(rs.sole_rot)[0][:, 0]
    np.testing.assert_allclose(np.asarray(U1)[0, 0, :, 0] @ t1, setup.wcfg.friction, rtol=1e-5)
    np.testing.assert_allclose(
        np.asarray(U2)[0, 0, :, 0] @ t1, 0.5 * setup.wcfg.friction, rtol=1e-5
    )


def test_threshold_scale_changes_the_contact_detection():
    p = perturb.perturb_params(_rows(contact_threshold_n=[15.0, math.nan]), 0.6, 30.0)
    np.testing.assert_allclose(p.ft_threshold_scale, [0.5, 1.0])
    np.testing.assert_allclose(p.qp_friction_scale, [1.0, 1.0])
    np.testing.assert_array_equal(p.noise_seed, [3 * 1_000_003, 3 * 1_000_003 + 1])


def _synthetic(n: int, flip: str | None = None) -> pd.DataFrame:
    """FF fails on the first half of n terrains, HS and the HAC variants always succeed;
    under ``flip`` HS fails everywhere."""
    rows = []
    for pert in ("nominal", "bad") if flip else ("nominal",):
        for t in range(n):
            ff = t >= n // 2
            hs = pert != "bad"
            for v, ok in (("FF", ff), ("HS", hs), ("FF+HAC", True), ("HS+HAC", True)):
                g = "proposed" if "+" in v else "none"
                rows.append({"experiment": "exp2", "variant": v, "gains": g, "success": ok,
                             "trial": t, "terrain_id": f"0:{t}", "perturbation": pert})  # fmt: skip
    return pd.DataFrame(rows)


def test_sensitivity_verdicts_follow_the_intervals_and_the_paired_test(tmp_path):
    from mjx_landing.analysis import sensitivity

    t = sensitivity.sensitivity_table(_synthetic(40, flip="bad"))
    row = t.set_index(["perturbation", "a", "b"])
    assert row.loc[("nominal", "HS", "FF"), "verdict"] == "holds"
    assert row.loc[("nominal", "HS", "FF"), "diff"] == pytest.approx(0.5)
    assert row.loc[("bad", "HS", "FF"), "verdict"] == "reversed"
    # The change is paired on the same terrains: HS went from +0.5 to -0.5 against FF.
    assert row.loc[("bad", "HS", "FF"), "change"] == pytest.approx(-1.0)
    assert row.loc[("bad", "HS", "FF"), "change_hi"] < 0
    assert row.loc[("nominal", "HS+HAC", "FF+HAC"), "verdict"] == "not shown"  # both always
    # One terrain: a bootstrap point, not evidence.
    one = sensitivity.sensitivity_table(_synthetic(2))
    assert set(one["verdict"]) == {"not shown"}
    paths = sensitivity.write_sensitivity(tmp_path, _synthetic(40, flip="bad"))
    md = paths[0].read_text()
    assert "reversed under bad" in md and {p.name for p in paths} >= {"sensitivity.png"}


def _ladder(n: int) -> tuple[pd.DataFrame, dict]:
    """A margin run under two perturbations: FF walks terrain t up to severity
    1 + t / n, HS up to 2 + t / n nominally and up to 0.5 + t / n under "bad"."""
    sev = {f"s{s:g}": float(s) for s in np.linspace(0.0, 3.0, 7)}
    limit = {("nominal", "FF"): 1.0, ("nominal", "HS"): 2.0, ("bad", "FF"): 1.0,
             ("bad", "HS"): 0.5}  # fmt: skip
    rows = [
        {"experiment": e, "variant": v, "gains": "proposed", "trial": t, "perturbation": p,
         "success": s < limit[(p, v)] + t / n}
        for (p, v) in limit for e, s in sev.items() for t in range(n)
    ]  # fmt: skip
    return pd.DataFrame(rows), sev


def test_the_margin_under_perturbations_ranks_the_variants_by_s50(tmp_path):
    from mjx_landing.analysis import sensitivity

    df, sev = _ladder(20)
    ranks, pairs = sensitivity.s50_table(df, sev, n_boot=200)
    r = ranks.set_index("perturbation")
    assert r.loc["nominal", "ranking"] == "HS > FF" and r.loc["nominal", "same_ranking"]
    assert r.loc["bad", "ranking"] == "FF > HS" and not r.loc["bad", "same_ranking"]
    assert r.loc["nominal", "s50 HS"] == pytest.approx(2.5, abs=0.1)
    p = pairs.set_index(["perturbation", "a", "b"])
    assert p.loc[("nominal", "HS", "FF"), "verdict"] == "holds"
    assert p.loc[("bad", "HS", "FF"), "verdict"] == "reversed"
    assert p.loc[("bad", "HS", "FF"), "change"] == pytest.approx(-1.5, abs=0.2)
    paths = sensitivity.write_margin_run(tmp_path, df, sev, {"setup": "synthetic"})
    names = {q.name for q in paths}
    assert {"margin.md", "s50_sensitivity.md", "s50_sensitivity.csv"} <= names
    md = (tmp_path / "s50_sensitivity.md").read_text()
    assert "| bad | FF > HS | NO |" in md
    # the margin itself is the nominal's: HS's s50 there is 2.5, not a mix with "bad"
    assert "2.5" in (tmp_path / "margin.md").read_text()
    # on a few terrains the rankings stand, but no difference is claimed
    few = sensitivity.s50_table(*_ladder(5), n_boot=200)[1]
    assert set(few["verdict"]) == {"not shown"} and (few["n_terrains"] == 5).all()


def test_a_perturbed_program_takes_the_fields_per_rollout():
    """The chunk program of a perturbed sweep vmaps the perturbed model fields and traces
    the perturbations; the unperturbed program of the same terrain does neither."""
    from mjx_landing.sim.runner import ChunkRunner

    r = ChunkRunner(2, verbose=False, progress=False, devices=1)
    plain = r.program("flat", {}, 1, compile=False)
    pert = r.program("flat", {}, 1, compile=False, perturbed=True)
    for k in perturb.BATCHED_FIELDS:
        assert getattr(plain.in_axes, k) is None and getattr(pert.in_axes, k) == 0, k
    assert pert.setup.rcfg.perturbed and not plain.setup.rcfg.perturbed
