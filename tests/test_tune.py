"""`mjx-landing tune`: argument checks, gain files, and the gradient against finite differences.

The gradient check (opt-in, MJX_LANDING_GRADCHECK=1) differentiates two 40-tick windows
of a 1-step heel-strike walk with HAC onto a 2 cm step, all 9 gains (log units), float32
(a float64 variant below): A from the 25-tick boundary just before HAC engages (the heel
impact inside), B 0.1 s later (HAC still acting). Central differences of the same
compiled function, at several steps, along a random direction and the gradient's, in one
vmapped call (every row its own theta); a rollout started from a diverged state rides
along to check the masking. Error = |FD - grad.u| / |grad|.

float64 (test_gradient_matches_central_differences_float64, jax_enable_x64 in a
subprocess; same windows and problem, the prefix also in float64; steps 1e-5, 1e-6, 1e-7;
tolerance 1e-2 of |grad|, fixed before any measurement) passes, with the controller's QP
differentiated through its unrolled iterations (`WBCConfig(qp_unrolled_gradient=True)`,
`qp.Settings.unrolled_gradient`, which `build_problem` uses; the simulated values are the
same). Error at h = 1e-5, 1e-6, 1e-7 (CPU, jax 0.10.2):

    A random     34.6 (a contact event within 1e-5)   3.6e-7   3.2e-6
    A gradient   34.6                                 1.7e-7   1.1e-7
    B random     0.0044                               2.3e-7   6.9e-7
    B gradient   0.0138                               5.9e-8   1.4e-6

With `qp`'s default frozen-step derivative (stop_gradient on the interior-point step
lengths, centring sigma, rho and the barrier floor) the float64 check fails, and shows
why: the finite differences are clean (at 1e-6 and 1e-7 they agree to 6 digits in both
windows; only window A's 1e-5 straddles a contact event, the ZMP term jumping by 1.36), so
J is smooth there and FD is its derivative, while the gradient is off by 15-30 %:

    float64                     grad.u    FD 1e-5   FD 1e-6    FD 1e-7    error 1e-5  1e-6   1e-7
    A (J = 5.1565, |grad| = 15.80)
      random                   -10.778   -733.39   -13.19940  -13.19947        45.7  0.153  0.153
      gradient                 +15.804   +740.80   +20.59464  +20.59460        45.9  0.303  0.303
    B (J = 6.1387, |grad| = 1.535)
      random                   -1.0261   -0.74869  -0.743792  -0.743793       0.181  0.184  0.184
      gradient                 +1.5347   +1.11603  +1.100830  +1.100830       0.273  0.283  0.283

Without any of those stop_gradients the errors are those of the unrolled derivative
above: the rest of the chain (MJX physics with its one-iteration solver, the controller,
HAC, the loss) differentiates exactly. Most of the error is the step lengths': without
only those three stop_gradients (sigma, rho and the floor kept) it is 0.014 (A random),
0.020 (A gradient), 0.0018 and 0.0012 (B). The frozen-step derivative is the
implicit-function derivative only at convergence; the controller runs 5 warm-started
iterations a tick, so it is not converged, and over 40 ticks the missing terms add up to
15-30 % of the directional derivative.

float32 (test_gradient_matches_central_differences) fails along the gradient in window
A: grad.u = +25.24, FD +29.15, -55.49, -31.97 at h = 1e-3, 1e-4, 3e-5, errors 0.155, 3.2,
2.3 (tolerance 0.05); the random direction is within its 0.25. In float32 the central
differences themselves are the noisy side: their sign flips between steps. With the
frozen-step QP derivative the float32 numbers were

    window A (J = 5.227, |grad| = 19.5)   h = 1e-3   1e-4    3e-5
      random   (grad.u = -13.30)   FD      -33.0     -5.06   -20.6     error 1.01  0.42  0.37
      gradient (grad.u = +19.51)   FD      +29.1     +108.8  +19.43    error 0.49  4.58  0.004
    window B (J = 6.143, |grad| = 1.54)
      random   (grad.u = -1.029)   FD      -0.776    -0.837  -0.874    error 0.16  0.12  0.10
      gradient (grad.u = +1.539)   FD      +1.096    +0.711  +1.486    error 0.29  0.54  0.034

and show where the noise comes from: in window A, J(+h) - J(-h) is dominated by the ZMP
term, which jumps by 4-6.5 (unweighted, i.e. 0.04-0.065 in J) at h = 1e-3 and, along the
gradient, 1e-4: contact events (a corner sphere touching down a physics step earlier)
that the pathwise gradient does not see. At 3e-5 the random direction's difference
(1.2e-3 in J) is still off by ~4e-4, some 1e-4 of J: float32 round-off amplified over 40
stiff ticks. So in float32 there is no clean band of steps for window A. Window B (in
contact, no touchdown inside) agrees to 10-16 % along the random direction at every step.
No smoothing is applied for the check (the tuner averages over terrains and caps
per-rollout gradient norms at the median, masked_mean_grad). The float32 test is marked
xfail (not strict), so a float32 gradient that starts agreeing shows as XPASS.

Cost on 2 CPU cores: float32, the window-start prefix with its forward compile and the
gradient compile (~4 min) take 379 s and the two calls 12 s on otherwise idle cores (610
s and 154 s beside a concurrent CPU job); float64 takes ~480 s in all. The compile of one
tick's gradient does not shrink with a shorter window or fewer rows (scan and vmap), so
no version of this check fits CI's budget (~200 s): it stays opt-in.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from mjx_landing import campaign, cli
from mjx_landing.cli import tune as cli_tune
from mjx_landing.config import gains
from mjx_landing.errors import InvalidConfig
from mjx_landing.tuning import grad as tune

# ---------------------------------------------------------------- cheap: no JAX compile


def _args(tmp_path, *extra):
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    cli_tune.add_parser(sub)
    return parser.parse_args(["tune", "--out", str(tmp_path / "out"), *extra])


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--method", "cma"], "unknown --method"),
        (["--terrains", "0"], "--terrains must be a positive"),
        (["--iterations", "0"], "--iterations must be a positive"),
        (["--lr", "-1"], "--lr must be a positive"),
        (["--terrain", "nowhere"], "neither a terrain preset"),
        (["--landings", "12"], "outside 1..11"),
        (["--landings", "3", "3"], "twice"),
        (["--window", "0"], "--window must be within"),
        (["--holdout-seed", "0"], "must differ from --seed"),
        (["--init", "tiny"], "neither a gain set"),
        (["--compare", "missing.toml"], "does not exist"),
        (["--style", "XX"], "unknown --style"),
    ],
)
def test_bad_arguments_raise_one_sentence(tmp_path, extra, words):
    with pytest.raises(InvalidConfig, match=words) as e:
        cli_tune.config_from_args(_args(tmp_path, *extra))
    assert "\n" not in str(e.value)


def test_defaults_and_cli_error_path(tmp_path, capsys):
    cfg = cli_tune.config_from_args(_args(tmp_path))
    assert cfg.terrain == "exp2" and cfg.landings == (3,)  # exp2's first tile landing
    assert cfg == tune.make_config(out=str(tmp_path / "out"))  # the same from plain values
    assert cfg.init_gains == gains.GainSet.preset("proposed")
    assert cfg.holdout == cfg.terrains and cfg.holdout_seed == cfg.seed + 1
    assert cfg.param_names == ("b1", "b2", "b3", "k1", "k2", "k3")
    # Through the CLI's error handling: one line on stderr, exit status 2, before JAX.
    for argv, words in (
        (["--terrains", "0"], "--terrains must be a positive"),
        (["--line-scan", "0.01", "-1"], "--line-scan steps must be positive"),
        (["--compare", str(tmp_path / "none.toml")], "does not exist"),
    ):
        t0 = time.perf_counter()
        code = cli.main(["tune", *argv, "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err.strip()
        assert code == 2 and words in err and "\n" not in err, (argv, err)
        assert time.perf_counter() - t0 < 20.0  # nothing compiled
    assert not (tmp_path / "o").exists()


def test_tuned_gains_toml_round_trips_through_table2_loader(tmp_path):
    g = {"m": [6.0, 0.11, 0.12], "b": [310.5, 4.0, 2.5], "k": [1200.0, 12.5, 5.0]}
    cfg = cli_tune.config_from_args(_args(tmp_path))
    tuned = tune.tuned_gain_set({"tuned_gains": g})
    best = {"iteration": 3, "loss": 1.5}
    p = tune.write_tuned_gains(tmp_path / "tuned_gains.toml", tuned, cfg, best)
    assert p.read_text().startswith("# tuned by mjx-landing tune --method grad")
    assert tune.gain_lists(gains.read_gain_file(p)) == g
    # What `table2 --gains FILE.toml` does with it: the file's gain set in the sweep.
    spec = campaign.load_sweep(
        "table2", overrides={"gains": [gains.gain_set_arg(str(p), "--gains").to_spec()]}
    )
    (got,) = spec.gains
    assert list(got.b) == g["b"] and list(got.k) == g["k"] and list(got.m) == g["m"]
    bad = tmp_path / "bad.toml"
    bad.write_text("[gains]\nb = [1.0, 2.0]\n")
    with pytest.raises(InvalidConfig, match="3 numbers"):
        gains.read_gain_file(bad)


def _fake_problem(f, grad):
    """A value_and_grad over (N, P) thetas, as GradProblem's, for a numpy loss."""

    def vg(th):
        th = np.atleast_2d(np.asarray(th, float))
        J = np.array([f(t) for t in th])
        aux = tune.WindowAux(*(np.ones(len(th)) for _ in tune.WindowAux._fields))
        return J, np.array([grad(t) for t in th]), aux._replace(alive=J < 1e9)

    return vg


def test_smoothing_estimators_on_a_quadratic_and_a_jump():
    """Gaussian smoothing (tune.smoothed_value_and_grad) on losses with known answers:
    a quadratic (both estimators: its gradient; antithetic pairs make the first-order one
    exact), and a unit jump at theta_0 = 0, which the pathwise gradient (0 everywhere)
    never sees and the zeroth-order estimate recovers: d/dtheta_0 E[1(theta_0 + s e > 0)]
    = phi(0) / s at 0. Tolerances: 4 standard errors of the Monte Carlo mean."""
    P, R, K, sig = 3, 2, 4000, 0.1
    c = np.array([0.3, -0.2, 0.5])
    quad = _fake_problem(lambda t: 0.5 * np.sum((t - c) ** 2), lambda t: t - c)
    theta = np.array([0.1, 0.1, -0.1])
    for est in ("zeroth", "first"):
        log = []
        vg = tune.smoothed_value_and_grad(quad, R, P, sig, K, est, seed=1, log=log)
        J, G, aux = vg(theta)
        assert J.shape == (R,) and G.shape == (R, P) and aux.alive.all()
        want = theta - c
        tol = 1e-9 if est == "first" else 4 * np.linalg.norm(want) / np.sqrt(K) + 1e-9
        np.testing.assert_allclose(G[0], want, atol=tol)
        np.testing.assert_allclose(J[0], 0.5 * np.sum(want**2) + 0.5 * P * sig**2, rtol=0.1)
        assert log and log[0]["cos_zeroth_first"] > 0.99
    jump = _fake_problem(lambda t: float(t[0] > 0), lambda t: np.zeros(P))
    vg = tune.smoothed_value_and_grad(jump, R, P, sig, K, "zeroth", seed=2)
    G = vg(np.zeros(P))[1]
    want0 = 1.0 / (sig * np.sqrt(2 * np.pi))
    # per pair: |e_0| / (2 s) (std sqrt(1 - 2/pi) / (2 s)); other coordinates: std 1 / (2 s)
    assert abs(G[0, 0] - want0) < 4 * np.sqrt(1 - 2 / np.pi) / (2 * sig * np.sqrt(K))
    assert np.abs(G[0, 1:]).max() < 4 * 0.5 / (sig * np.sqrt(K))
    first = tune.smoothed_value_and_grad(jump, R, P, sig, K, "first", seed=2)(np.zeros(P))[1]
    assert np.all(first == 0.0)


def test_log_parameterization_and_masking():
    import jax.numpy as jnp

    base = gains.GainSet.preset("proposed")
    names = tune.BK_NAMES + tune.M_NAMES
    theta = np.linspace(-30.0, 3.0, len(names))  # far negative: still positive gains
    g = tune.theta_to_gains(jnp.asarray(theta, jnp.float32), base, names)
    gn = tune.gains_from_theta(theta, base, names)
    for n in "mbk":
        np.testing.assert_allclose(np.asarray(getattr(g, n)), gn[n], rtol=1e-5)
        assert np.all(np.asarray(getattr(g, n)) > 0)
    J = np.array([1.0, 2.0, np.nan, 4.0])
    G = np.array([[1.0, 1.0], [3.0, 1.0], [1.0, 1.0], [np.inf, 0.0]])
    aux = tune.WindowAux(np.array([True, True, True, True]), *([None] * 5))
    loss, grad, ok = tune.masked_mean_grad(J, G, aux)
    assert ok.tolist() == [True, True, False, False] and loss == 1.5
    np.testing.assert_allclose(grad, [2.0, 1.0])
    aux = tune.WindowAux(np.array([False] * 4), *([None] * 5))
    loss, grad, ok = tune.masked_mean_grad(J, G, aux)
    assert math.isnan(loss) and not ok.any() and np.all(grad == 0)


def _quadratic_with_a_jump(c, jump_at, calls):
    """A stand-in for GradProblem.value_and_grad: 2 windows, J = |theta - c|^2 plus a
    jump of 0.5 past theta_0 = jump_at that the gradient cannot see (as a contact event)."""

    def vg(theta):
        th = np.broadcast_to(np.asarray(theta, float), (2, c.size))
        calls.append(th[0].copy())
        J = ((th - c) ** 2).sum(axis=1) + 0.5 * (th[:, 0] > jump_at)
        G = 2.0 * (th - c)
        aux = tune.WindowAux(np.ones(2, bool), J, J, J, J, np.full(2, 300.0))
        return J, G, aux

    return vg


def test_optimize_rejects_steps_that_raise_the_loss(tmp_path):
    cfg = cli_tune.config_from_args(_args(tmp_path, "--iterations", "12", "--lr", "0.4"))
    base = cfg.init_gains
    c = np.array([0.3, -0.2, 0.1, 0.0, 0.05, -0.1])  # the smooth part's minimum
    calls = []
    history, scan, best = tune.optimize(
        _quadratic_with_a_jump(c, 0.35, calls), cfg, base, (1e-3, 0.1), verbose=False
    )
    assert len(history) == cfg.iterations + 1 and len(calls) == len(history) + len(scan)
    start = history[0]["loss"]
    assert best["accepted"] and best["loss"] == min(r["loss"] for r in history) < start
    verdicts = [r["accepted"] for r in history[1:]]
    assert any(verdicts) and not all(verdicts)  # lr 0.4 overshoots the jump and the minimum
    best_so_far, lr = start, cfg.lr
    for prev, r in zip(history, history[1:], strict=False):
        assert r["accepted"] == (r["loss"] < best_so_far)
        # a rejection halves the step of the next proposal, an acceptance keeps it
        lr = lr * (1.0 if r["accepted"] else 0.5)
        if r["lr_next"] is not None:
            assert r["lr_next"] == pytest.approx(lr)
        assert r["step_lr"] == prev["lr_next"]
        best_so_far = min(best_so_far, r["loss"]) if r["accepted"] else best_so_far
    # after a rejection the next proposal starts again from the best iterate, along the
    # same Adam direction, half as far
    for i in range(1, len(history) - 1):
        if not history[i]["accepted"]:
            b = max((r for r in history[:i] if r["accepted"]), key=lambda r: r["iteration"])
            tb, t1, t2 = (np.asarray(x["theta"]) for x in (b, history[i], history[i + 1]))
            np.testing.assert_allclose(t2 - tb, 0.5 * (t1 - tb), atol=1e-12)
    # line scan of a quadratic: first order right at a small step, not at a large one
    assert [p["step"] for p in scan] == [1e-3, 0.1]
    assert abs(scan[0]["loss"] - scan[0]["predicted"]) < 1e-5
    assert scan[1]["loss"] > scan[1]["predicted"]


def test_holdout_spec_uses_inline_gain_sets(tmp_path):
    comp = tmp_path / "proposed.toml"  # a stem that is a reserved gain-set name
    gains.write_gain_file(comp, gains.GainSet.preset("large"))
    cfg = cli_tune.config_from_args(_args(tmp_path, "--compare", str(comp), "--holdout", "3"))
    small = gains.GainSet.preset("small")
    spec = tune.holdout_spec(cfg, small)
    assert [g.name for g in spec.gains] == ["tuned", "proposed", "proposed_file"]
    assert (spec.gains[0].b, spec.gains[2].k) == (small.b, gains.GainSet.preset("large").k)
    assert spec.seed == 1 and spec.terrains == 3 and spec.variants == ("HS+HAC",)
    assert spec.chunk_size == spec.n_rollouts == 9  # one chunk: one compile


def test_landing_windows():
    from mjx_landing.sim.walk import WalkSetup

    plan = WalkSetup.create("HS", 10).plan
    w = tune.landing_windows(plan, [3, 4], window=0.3)
    assert w.landing.tolist() == [3, 4] and w.foot.tolist() == list(plan.swing_foot_id[2:4])
    assert np.all(w.earliest % w.grid == 0) and np.all(w.earliest < w.touchdown)
    assert np.all(w.latest > w.touchdown) and w.length == 300
    short = WalkSetup.create("HS", 1, t_final=0.2).plan
    with pytest.raises(InvalidConfig, match="past the end"):
        tune.landing_windows(short, [2], window=0.5)


# ------------------------------------------------------- the gradient, against FD

# Opt-in: the compiled gradient of one control tick (MJX physics, whole-body QP and HAC,
# reverse mode, jax.checkpoint) takes minutes to compile on 2 CPU cores, more than the
# CI budget leaves. Run with MJX_LANDING_GRADCHECK=1.
GRADCHECK = os.environ.get("MJX_LANDING_GRADCHECK", "") not in ("", "0")
WINDOW_S = 0.04  # s: 40 control ticks
CONTACT_DELAY_S = 0.1  # s after HAC engages: the in-contact window
STEPS = tuple(
    float(x) for x in os.environ.get("MJX_LANDING_GRADCHECK_STEPS", "1e-3,1e-4,3e-5").split(",")
)  # central-difference steps in log-gain units
# |FD - grad.u| / |grad| allowed at the best step, window A
RTOL = {"random": 0.25, "gradient": 0.05}


def _build_grad_problem(tmpdir):
    """A 2 cm step under landing 1 of a 1-step HS walk; two 40-tick windows.

    Window A starts on the 25-tick grid just before HAC engages at the touchdown on the
    step (heel impact inside), window B 0.1 s later (the foot on the step, HAC still
    active until the heel roll ends). 16 rows: even rows A, odd rows B. The dtype is
    JAX's default float (float32; float64 under jax_enable_x64).
    """
    path = Path(tmpdir) / "step2cm.toml"
    path.write_text('name = "step2cm"\nkind = "obstacle"\nfootstep = 1\nheight = 0.02\n')
    base = gains.GainSet.preset("proposed")
    prob = tune.build_problem(
        terrain=str(path),
        seed=0,
        trials=[0],
        landings=[1],
        init_gains=base,
        names=tune.BK_NAMES + tune.M_NAMES,
        steps=1,
        window=WINDOW_S,
        start_delays=(0.0, CONTACT_DELAY_S),
        gait_overrides={"t_init": 0.6, "t_final": 0.8},
        verbose=False,
    )
    batch = prob.replicate(8)
    return prob, batch.compile(verbose=False)


@pytest.fixture(scope="module")
def grad_problem(tmp_path_factory):
    return _build_grad_problem(tmp_path_factory.mktemp("terrain"))


def _fd_check(prob, batch, steps) -> dict:
    """Central differences at `steps` against grad.u, windows A and B, along a random
    direction, then (second call) along each window's gradient. Returns
    {"A/random": {...}, ...} with grad.u, FD per step, |FD - grad.u| / |grad|, J, |grad|,
    and the two calls' times."""
    import jax

    assert prob.rollouts["hac_engaged_in_search"] == [True, True]
    print("windows:", prob.rollouts)
    print("timings [s]:", {**prob.timings, **batch.timings})
    P, R = prob.n_params, batch.foot.shape[0]
    assert R == 16 and len(steps) == 3
    # Row 14 (window A) starts from a diverged state: it must fail and be masked.
    (d, contact), rest = batch.carry0[0], batch.carry0[1:]  # carry: ((data, contacts), ...)
    qvel = np.asarray(d.qvel).copy()
    qvel[14, 6:] = 1e4
    batch.carry0 = ((d.replace(qvel=jax.numpy.asarray(qvel)), contact),) + rest
    rng = np.random.default_rng(0)
    v = rng.normal(size=P)
    v /= np.linalg.norm(v)
    dirs = {"A": v, "B": v}
    results, call_s = {}, {}
    for call in ("random", "gradient"):
        th = np.zeros((R, P))
        for w, off in (("A", 0), ("B", 1)):
            for i, h in enumerate(steps):
                th[2 * (1 + 2 * i) + off] = h * dirs[w]
                th[2 * (2 + 2 * i) + off] = -h * dirs[w]
        t0 = time.perf_counter()
        J, G, aux = batch.value_and_grad(th)
        call_s[call] = time.perf_counter() - t0
        assert J.dtype == np.dtype(str(prob.dtype)) and G.dtype == J.dtype
        assert not bool(aux.alive[14]) and all(bool(aux.alive[r]) for r in range(R) if r != 14)
        loss, g_masked, ok = tune.masked_mean_grad(J, G, aux)
        assert not ok[14] and ok.sum() == R - 1 and np.all(np.isfinite(g_masked))
        assert J[15] == J[1]  # the same row twice: deterministic
        for w, off in (("A", 0), ("B", 1)):
            g = np.asarray(G[off], float)
            assert np.all(np.isfinite(g)) and np.linalg.norm(g) > 0
            u = dirs[w]
            exact = float(g @ u)
            fd = [
                float(J[2 * (1 + 2 * i) + off] - J[2 * (2 + 2 * i) + off]) / (2 * h)
                for i, h in enumerate(steps)
            ]
            rel = [abs(f - exact) / np.linalg.norm(g) for f in fd]
            terms = {}
            for term in ("com", "zmp", "foot_z", "impact"):
                a = np.asarray(getattr(aux, term), float)
                diff = [float(a[4 * i + 2 + off] - a[4 * i + 4 + off]) for i in range(len(steps))]
                terms[term] = {"centre": float(a[off]), "plus_minus_minus": diff}
                print(f"  {w} {term}: centre {a[off]:.6g}, J(+h) - J(-h) {diff}")
            results[f"{w}/{call}"] = {
                "J": float(J[off]),
                "grad_norm": float(np.linalg.norm(g)),
                "grad_u": exact,
                "fd": fd,
                "rel": rel,
                "terms": terms,
            }
            print(
                f"window {w}, {call} direction: J = {float(J[off]):.10g}, grad.u = "
                f"{exact:.8g}, FD(h={list(steps)}) = {[f'{f:.8g}' for f in fd]}, "
                f"|FD - grad.u| / |grad| = {[f'{r:.3g}' for r in rel]}, "
                f"|grad| = {np.linalg.norm(g):.6g}",
                flush=True,
            )
            if call == "random":
                dirs[w] = g / np.linalg.norm(g)
    return {
        "dtype": str(prob.dtype),
        "steps": list(steps),
        "results": results,
        "timings_s": {
            **prob.timings,
            **batch.timings,
            **{f"call_{k}_s": v for k, v in call_s.items()},
        },
    }


@pytest.mark.slow
@pytest.mark.skipif(not GRADCHECK, reason="set MJX_LANDING_GRADCHECK=1 (compiles for minutes)")
@pytest.mark.xfail(
    reason="float32 central differences through an impact have no clean step (module "
    "docstring: window A along the gradient, 0.155 > 0.05); float64 passes",
    strict=False,
)
def test_gradient_matches_central_differences(grad_problem):
    prob, batch = grad_problem
    out = _fd_check(prob, batch, STEPS)
    assert out["dtype"] == "float32"
    for call in ("random", "gradient"):
        r = out["results"][f"A/{call}"]
        assert min(r["rel"]) < RTOL[call], (call, r)


# float64 (jax_enable_x64, process-global: in a subprocess, so no other test changes
# dtype). Round-off in J is ~1e-12 there (float32's ~4e-4 scaled by eps 2.2e-16 /
# 1.2e-7), an FD error of ~1e-12 / (2 * 1e-7) = 5e-6 against |grad| ~ 1..20; steps this
# small are (almost surely) below any contact event's switch. Tolerance 1e-2 of |grad|
# at the best step, every window and direction, fixed before any measurement: the QP's
# frozen-step derivative fails it (0.15-0.30), the unrolled derivative that
# `build_problem` uses passes at 1e-7..3e-6 (module docstring).
STEPS64 = (1e-5, 1e-6, 1e-7)
RTOL64 = 1e-2


@pytest.mark.slow
@pytest.mark.skipif(not GRADCHECK, reason="set MJX_LANDING_GRADCHECK=1 (compiles for minutes)")
def test_gradient_matches_central_differences_float64(tmp_path):
    out = tmp_path / "gradcheck64.json"
    root = Path(__file__).resolve().parents[1]
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]),
    }
    steps = ",".join(map(str, STEPS64))
    cmd = [sys.executable, __file__, "--float64", "--steps", steps, "--out", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=7200)
    print(r.stdout)
    assert r.returncode == 0, r.stderr[-4000:]
    res = json.loads(out.read_text())
    assert res["dtype"] == "float64"
    bad = {k: v["rel"] for k, v in res["results"].items() if not min(v["rel"]) < RTOL64}
    assert not bad, bad


def _main(argv=None) -> int:
    """The check in this process, as the float64 test's subprocess runs it."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--float64", action="store_true")
    ap.add_argument("--steps", default=",".join(map(str, STEPS)))
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    import jax

    if a.float64:
        jax.config.update("jax_enable_x64", True)
    steps = tuple(float(x) for x in a.steps.split(","))
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        prob, batch = _build_grad_problem(d)
        res = _fd_check(prob, batch, steps)
    res["timings_s"]["total_s"] = time.perf_counter() - t0
    Path(a.out).write_text(json.dumps(res, indent=1))
    print(json.dumps({k: v["rel"] for k, v in res["results"].items()}), res["timings_s"])
    return 0


if __name__ == "__main__":
    sys.exit(_main())
