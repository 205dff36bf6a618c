"""Response surfaces in the coded factors, the recommended gains and the trade-off.

Success: a binomial logit GLM (ridge-penalized when the maximum-likelihood fit
separates, a constant when every rollout succeeded or failed). Errors: quadratic (or
poorer, as the points allow) OLS models of their logs. The recommendation follows
:data:`SCALARIZATION`; the trade-off is foot tracking against CoM/ZMP tracking. With the
``s50`` response: an OLS model of s50 itself (:func:`fit_s50_surface`) and the
recommendation of :data:`S50_RULE` (:func:`recommend_s50`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from mjx_landing.config.gains import GainSet
from mjx_landing.tuning.doe.config import GAIN_KEYS, MODEL_KINDS, RESPONSES, DoeConfig
from mjx_landing.tuning.doe.design import coded_to_gains, gains_to_coded, round_sig

__all__ = [
    "BODY_RESPONSES",
    "FOOT_RESPONSES",
    "S50_RULE",
    "SCALARIZATION",
    "FittedModel",
    "Recommendation",
    "S50Surface",
    "Surface",
    "candidates",
    "fit_s50_surface",
    "fit_surface",
    "model_front",
    "nondominated",
    "objective",
    "pareto_front",
    "recommend",
    "recommend_s50",
    "trade_off_point",
]

#: How the recommendation is chosen (also written into doe.md).
SCALARIZATION = (
    "Among candidate gains inside the factor ranges (a scrambled Sobol set of coded points "
    "plus the design points), keep those whose predicted success probability is within "
    "`success_tolerance` of the best predicted success; among them pick the one that "
    "minimizes J(x) = sum_j w_j * yhat_j(x) / ref_j / sum_j w_j, where yhat_j is the "
    "response surface of error j, ref_j the median of its per-point means over the design "
    "and w_j the weights of [analysis.weights]. Gains are then rounded to 4 significant "
    "digits."
)
#: How the recommendation is chosen with the ``s50`` response (also written into doe.md).
S50_RULE = (
    "Fit an OLS surface of the per-point s50 itself (not its log: a point that fails "
    "already at the lowest level has s50 = 0) in the coded factors; a censored s50 (success "
    ">= 50 % up to the highest level, or < 50 % already at the lowest) is kept at that "
    "bound, so the surface understates the margin of points censored above. Among "
    "candidate gains inside the factor ranges (a scrambled Sobol set of coded points plus "
    "the design points and the centre), pick the one that MAXIMIZES the predicted s50. "
    "Gains are then rounded to 4 significant digits."
)
#: The foot tracking errors of the trade-off (its x axis).
FOOT_RESPONSES: tuple[str, ...] = ("foot_z_error_m", "foot_z_vel_error_mps")
#: The balance errors of the trade-off (its y axis).
BODY_RESPONSES: tuple[str, ...] = ("com_error_rms_m", "zmp_error_rms_m")


# --------------------------------------------------------------------------- models


def _terms(k: int, kind: str) -> list[tuple[int, ...]]:
    lin = [(i,) for i in range(k)]
    inter = [(i, j) for i in range(k) for j in range(i + 1, k)]
    sq = [(i, i) for i in range(k)]
    return {
        "quadratic": lin + inter + sq,
        "pure-quadratic": lin + sq,
        "interaction": lin + inter,
        "linear": lin,
        "constant": [],
    }[kind]


def _matrix(X: np.ndarray, terms: Sequence[tuple[int, ...]]) -> np.ndarray:
    X = np.atleast_2d(np.asarray(X, np.float64))
    cols = [np.ones(X.shape[0])]
    for t in terms:
        c = np.ones(X.shape[0])
        for i in t:
            c = c * X[:, i]
        cols.append(c)
    return np.column_stack(cols)


def _term_name(t: tuple[int, ...], names: Sequence[str]) -> str:
    if len(t) == 1:
        return names[t[0]]
    if t[0] == t[1]:
        return f"{names[t[0]]}^2"
    return f"{names[t[0]]}:{names[t[1]]}"


def _choose_kind(X: np.ndarray, wanted: str) -> tuple[str, list[str]]:
    """The richest estimable model kind (full rank, some residual dof) for points ``X``."""
    n, k = X.shape
    kinds = MODEL_KINDS if wanted == "auto" else MODEL_KINDS[MODEL_KINDS.index(wanted) :]
    notes: list[str] = []
    for kind in kinds:
        terms = _terms(k, kind)
        p = 1 + len(terms)
        margin = max(2, math.ceil(0.25 * p))
        if n >= p + margin and np.linalg.matrix_rank(_matrix(X, terms)) == p:
            if wanted != "auto" and kind != wanted:
                notes.append(
                    f"the {wanted} model is not estimable from {n} points; fitted the "
                    f"{kind} model instead"
                )
            return kind, notes
    notes.append(f"{n} point(s) are too few for a linear model; fitted a constant")
    return "constant", notes


@dataclass
class FittedModel:
    """A fitted response surface in the coded factors.

    ``link``: ``"logit"`` (success probability), ``"log"`` (error response) or
    ``"identity"`` (s50). ``method`` says how it was fitted; ``notes`` what went wrong, in
    words.
    """

    response: str
    kind: str
    terms: list[tuple[int, ...]]
    params: np.ndarray
    link: str
    method: str
    n_points: int
    factor_names: tuple[str, ...]
    r2: float | None = None
    constant: float | None = None
    notes: list[str] = field(default_factory=list)

    def predict(self, X) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, np.float64))
        if self.constant is not None:
            return np.full(X.shape[0], self.constant)
        eta = _matrix(X, self.terms) @ self.params
        if self.link == "logit":
            return 1.0 / (1.0 + np.exp(-np.clip(eta, -50, 50)))
        if self.link == "identity":
            return eta
        return np.exp(np.clip(eta, -700, 700))

    def coefficients(self) -> pd.DataFrame:
        names = ["intercept", *(_term_name(t, self.factor_names) for t in self.terms)]
        if self.constant is not None:
            return pd.DataFrame({"term": ["constant"], "coef": [self.constant]})
        return pd.DataFrame({"term": names, "coef": self.params})

    @property
    def flat(self) -> bool:
        return self.constant is not None or len(self.terms) == 0


@dataclass
class Surface:
    """The fitted models: ``success`` and one per modelled error response."""

    success: FittedModel
    errors: dict[str, FittedModel]
    refs: dict[str, float]
    """Normalizers of the objective: median of the per-point means of each response."""
    notes: list[str]


def _constant_success(K: float, N: float, n_points: int, names) -> FittedModel | None:
    """The flat success model when no GLM can be fitted (no rollouts, or every rollout
    succeeded or every one failed), else None."""
    if N == 0:
        return FittedModel(
            "success",
            "constant",
            [],
            np.zeros(1),
            "logit",
            "no rollouts",
            0,
            names,
            constant=math.nan,
            notes=["success: no rollouts to model"],
        )
    if K == N or K == 0:
        what = "succeeded" if K == N else "failed"
        return FittedModel(
            "success",
            "constant",
            [],
            np.zeros(1),
            "logit",
            "constant (no GLM)",
            n_points,
            names,
            constant=K / N,
            notes=[
                f"success: every rollout {what} at every design point ({int(K)}/{int(N)}); "
                "the success surface is flat, so the recommendation "
                + ("minimizes the errors only" if K == N else "cannot rank the gains by success")
            ],
        )
    return None


def _mle_logit(model) -> tuple[np.ndarray | None, str | None]:
    """The maximum-likelihood fit's coefficients and what makes them unusable (None if
    nothing does)."""
    from statsmodels.tools.sm_exceptions import (
        ConvergenceWarning,
        PerfectSeparationError,
        PerfectSeparationWarning,
    )

    problem = None
    params = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            res = model.fit()
            params = np.asarray(res.params, np.float64)
            if not bool(getattr(res, "converged", True)):
                problem = "the IRLS fit did not converge"
        except (PerfectSeparationError, np.linalg.LinAlgError, ValueError) as e:
            problem = f"the fit failed ({type(e).__name__})"
    cats = {w.category for w in caught}
    if problem is None and PerfectSeparationWarning in cats:
        problem = "perfect separation (some points are fitted at exactly 0 % or 100 %)"
    if problem is None and ConvergenceWarning in cats:
        problem = "the IRLS fit did not converge"
    if problem is None and (params is None or not np.all(np.isfinite(params))):
        problem = "the fit returned non-finite coefficients"
    if problem is None and np.max(np.abs(params[1:]), initial=0.0) > 10.0:
        problem = "quasi-separation (coefficients beyond 10 logits per coded unit)"
    return params, problem


def _fit_success(P: pd.DataFrame, X: np.ndarray, cfg: DoeConfig) -> FittedModel:
    import statsmodels.api as sm

    names = cfg.factor_names
    k = P["k"].to_numpy(np.float64)
    n = P["n"].to_numpy(np.float64)
    keep = n > 0
    k, n, X = k[keep], n[keep], X[keep]
    flat = _constant_success(float(k.sum()), float(n.sum()), len(k), names)
    if flat is not None:
        return flat
    kind, notes = _choose_kind(X, cfg.model)
    notes = [f"success: {s}" for s in notes]
    terms = _terms(X.shape[1], kind)
    model = sm.GLM(np.column_stack([k, n - k]), _matrix(X, terms), family=sm.families.Binomial())
    params, problem = _mle_logit(model)
    if problem is None:
        method = f"binomial GLM, logit link, maximum likelihood ({kind})"
        return FittedModel(
            "success", kind, terms, params, "logit", method, len(k), names, notes=notes
        )
    alpha = np.r_[0.0, np.full(len(terms), cfg.ridge_alpha)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reg = model.fit_regularized(method="elastic_net", alpha=alpha, L1_wt=0.0)
    params = np.asarray(reg.params, np.float64)
    notes.append(
        f"success: the maximum-likelihood logit fit is unusable ({problem}); fitted a "
        f"ridge-penalized logit instead (alpha = {cfg.ridge_alpha:g}, intercept unpenalized): "
        "its coefficients are shrunk towards 0 and have no standard errors"
    )
    method = f"binomial GLM, logit link, ridge-penalized ({kind})"
    return FittedModel("success", kind, terms, params, "logit", method, len(k), names, notes=notes)


def _fit_error(P: pd.DataFrame, X: np.ndarray, r: str, cfg: DoeConfig) -> FittedModel | None:
    import statsmodels.api as sm

    y = P[r].to_numpy(np.float64)
    ok = np.isfinite(y) & (y > 0)
    names = cfg.factor_names
    if not ok.any():
        return None
    Xo, yo = X[ok], np.log(y[ok])
    kind, notes = _choose_kind(Xo, cfg.model)
    notes = [f"{r}: {s}" for s in notes]
    if ok.sum() < len(y):
        notes.append(
            f"{r}: {int(len(y) - ok.sum())} point(s) without a successful rollout are left out"
        )
    terms = _terms(X.shape[1], kind)
    res = sm.OLS(yo, _matrix(Xo, terms)).fit()
    r2 = float(res.rsquared) if kind != "constant" and np.isfinite(res.rsquared) else None
    return FittedModel(
        r,
        kind,
        terms,
        np.asarray(res.params, np.float64),
        "log",
        f"OLS of log({r}) ({kind})",
        int(ok.sum()),
        names,
        r2=r2,
        notes=notes,
    )


def fit_surface(points: pd.DataFrame, cfg: DoeConfig) -> Surface:
    """Fit the success GLM and the error OLS models to :func:`point_responses`'s table.

    The model kind is the richest of :data:`MODEL_KINDS` that the points can estimate
    (full rank and at least ``max(2, p / 4)`` residual degrees of freedom), or the one
    of ``[analysis] model``. Perfect or quasi separation falls back to a ridge-penalized
    logit, all-success (or all-failure) to a constant, both said in ``notes``.
    """
    X = points[[f"x_{f}" for f in cfg.factor_names]].to_numpy(np.float64)
    success = _fit_success(points, X, cfg)
    errors: dict[str, FittedModel] = {}
    refs: dict[str, float] = {}
    notes = list(success.notes)
    for r in RESPONSES:
        m = _fit_error(points, X, r, cfg)
        if m is None:
            notes.append(f"{r}: no point has a successful rollout with a value; not modelled")
            continue
        errors[r] = m
        notes.extend(m.notes)
        v = points[r].to_numpy(np.float64)
        v = v[np.isfinite(v) & (v > 0)]
        refs[r] = float(np.median(v))
    return Surface(success, errors, refs, notes)


# --------------------------------------------------------------------------- recommend


@dataclass
class Recommendation:
    """The recommended gains and what the models predict there and at ``proposed``."""

    gains: dict[str, float]
    """``m1``..``k3``, rounded to 4 significant digits."""
    coded: dict[str, float]
    predicted: dict[str, float]
    """``success`` probability, each modelled error and ``objective`` (J)."""
    proposed_coded: dict[str, float]
    proposed_predicted: dict[str, float]
    p_max: float
    n_candidates: int
    n_feasible: int
    notes: list[str]


def objective(surface: Surface, cfg: DoeConfig, X: np.ndarray) -> np.ndarray:
    """The predicted objective J of :data:`SCALARIZATION` at coded points ``X``."""
    w = cfg.weights_dict
    num = np.zeros(len(X))
    den = 0.0
    for r, m in surface.errors.items():
        if w.get(r, 0.0) > 0 and surface.refs.get(r, 0.0) > 0:
            num += w[r] * m.predict(X) / surface.refs[r]
            den += w[r]
    return num / den if den > 0 else np.full(len(X), math.nan)


def _observed_objective(points: pd.DataFrame, surface: Surface, cfg: DoeConfig) -> np.ndarray:
    """J of the observed per-point means (NaN where a weighted response is missing)."""
    w = cfg.weights_dict
    num = np.zeros(len(points))
    den = 0.0
    for r, ref in surface.refs.items():
        if w.get(r, 0.0) > 0 and ref > 0:
            num = num + w[r] * points[r].to_numpy(np.float64) / ref
            den += w[r]
    return num / den if den > 0 else np.full(len(points), np.nan)


def _predict_all(surface: Surface, cfg: DoeConfig, X: np.ndarray) -> dict[str, float]:
    out = {"success": float(surface.success.predict(X)[0])}
    for r, m in surface.errors.items():
        out[r] = float(m.predict(X)[0])
    out["objective"] = float(objective(surface, cfg, X)[0])
    return out


def candidates(k: int, n: int, seed: int) -> np.ndarray:
    """At least ``n`` (a power of 2, >= 16) scrambled Sobol points in ``[-1, 1]^k``,
    reproducible from ``seed``."""
    from scipy.stats import qmc

    m = max(4, math.ceil(math.log2(n)))
    U = qmc.Sobol(d=k, scramble=True, rng=np.random.default_rng([seed, 7919])).random_base2(m)
    return 2.0 * U - 1.0


def _best_observed(
    points: pd.DataFrame | None, surface: Surface, cfg: DoeConfig, notes: list[str]
) -> np.ndarray:
    """With every model flat: the best observed design point (highest success, then
    lowest observed J), or the centre without ``points``."""
    if points is not None and len(points):
        obs = points[[f"x_{f}" for f in cfg.factor_names]].to_numpy(np.float64)
        jo = _observed_objective(points, surface, cfg)
        order = np.lexsort((np.nan_to_num(jo, nan=np.inf), -points["p"].to_numpy(float)))
        name = points["name"].iloc[order[0]]
        notes.append(
            "every response surface is flat (too few points for a model that depends on "
            f"the gains): recommended the best observed design point, {name}"
        )
        return obs[order[0]]
    notes.append("every response surface is flat: recommended the centre of the ranges")
    return np.zeros(len(cfg.factors))


def _range_notes(cfg: DoeConfig, xb: np.ndarray, xp: np.ndarray) -> list[str]:
    """Warnings about the recommendation at a range's edge and ``proposed`` outside."""
    notes = []
    edge = [f.name for f, x in zip(cfg.factors, xb, strict=True) if abs(x) > 0.98]
    if edge:
        notes.append(
            f"{', '.join(edge)} sit(s) at the edge of the range: the optimum may lie outside; "
            "consider widening the range in the config"
        )
    out_of = [f.name for f, x in zip(cfg.factors, xp, strict=True) if abs(x) > 1.0 + 1e-9]
    if out_of:
        notes.append(
            f"the proposed gains lie outside the ranges in {', '.join(out_of)}: their "
            "predictions are extrapolated"
        )
    return notes


def recommend(
    surface: Surface,
    cfg: DoeConfig,
    design_coded,
    seed: int = 0,
    points: pd.DataFrame | None = None,
) -> Recommendation:
    """Recommended gains by the rule :data:`SCALARIZATION` (no extrapolation).

    When every model is flat (too few points, or nothing varies), the models cannot rank
    the candidates: the best observed design point of ``points`` (highest success, then
    lowest observed J) is recommended instead, or the centre without ``points``; a note
    says so.
    """
    k = len(cfg.factors)
    Xd = np.atleast_2d(np.asarray(design_coded, np.float64))
    C = np.vstack([candidates(k, cfg.candidates, seed), Xd, np.zeros((1, k))])
    p = surface.success.predict(C)
    notes: list[str] = []
    if not np.all(np.isfinite(p)):
        p = np.zeros(len(C))
    p_max = float(p.max())
    feas = p >= p_max - cfg.success_tolerance - 1e-12
    J = objective(surface, cfg, C)
    if not np.all(np.isfinite(J)):
        J = -p
        notes.append("no error response could be modelled: the recommendation maximizes success")
    if surface.success.flat and all(m.flat for m in surface.errors.values()):
        best = _best_observed(points, surface, cfg, notes)
    else:
        idx_f = np.flatnonzero(feas)
        best = C[idx_f[int(np.argmin(J[idx_f]))]]
    return _recommendation_at(
        cfg, best, lambda X: _predict_all(surface, cfg, X), p_max, len(C), int(feas.sum()), notes
    )


def _recommendation_at(
    cfg: DoeConfig, best: np.ndarray, predict, p_max: float, n_cand: int, n_feas: int, notes
) -> Recommendation:
    """The `Recommendation` at coded point ``best``: gains rounded to 4 significant digits
    and kept in the ranges, ``predict(X)`` (a dict of predictions at one coded point) there
    and at ``proposed``, and the range notes."""
    raw = coded_to_gains(cfg, best[None, :]).iloc[0].to_dict()
    gains = {key: round_sig(float(raw[key]), 4) for key in GAIN_KEYS}
    for f in cfg.factors:
        gains[f.name] = float(min(max(gains[f.name], f.lo), f.hi))
    xb = np.clip(gains_to_coded(cfg, gains)[0], -1.0, 1.0)
    xp = gains_to_coded(cfg, GainSet.preset("proposed").flat())[0]
    notes += _range_notes(cfg, xb, xp)
    return Recommendation(
        gains=gains,
        coded={f.name: float(x) for f, x in zip(cfg.factors, xb, strict=True)},
        predicted=predict(xb[None, :]),
        proposed_coded={f.name: float(x) for f, x in zip(cfg.factors, xp, strict=True)},
        proposed_predicted=predict(xp[None, :]),
        p_max=p_max,
        n_candidates=n_cand,
        n_feasible=n_feas,
        notes=notes,
    )


# --------------------------------------------------------------------------- s50


@dataclass
class S50Surface:
    """The OLS surface of s50 in the coded factors and what it was fitted from."""

    model: FittedModel
    s_min: float
    s_max: float
    """The lowest and highest tested severity levels (the censoring bounds)."""
    n_above: int
    n_below: int
    """Points whose s50 is censored above (kept at ``s_max``) and below (at ``s_min``)."""
    notes: list[str]


def fit_s50_surface(points: pd.DataFrame, cfg: DoeConfig) -> S50Surface:
    """OLS of the per-point ``s50`` (:func:`point_s50`'s table) in the coded factors, the
    richest estimable kind as in :func:`fit_surface`. Censored points are kept at their
    bound (:data:`S50_RULE`); ``notes`` count them."""
    import statsmodels.api as sm

    names = cfg.factor_names
    X = points[[f"x_{f}" for f in names]].to_numpy(np.float64)
    y = points["s50"].to_numpy(np.float64)
    cens = points["censored"].where(points["censored"].notna(), None).tolist()
    n_above = sum(c == "above" for c in cens)
    n_below = sum(c == "below" for c in cens)
    s_min, s_max = 0.0, float(cfg.max_severity)
    notes: list[str] = []
    if n_above or n_below:
        notes.append(
            f"s50: {n_above} point(s) censored above (s50 >= {s_max:g}) and {n_below} below "
            f"(s50 <= {s_min:g}) are kept at the bound"
        )
    if n_above == len(y) and len(y):
        notes.append(
            f"s50: every point succeeds >= 50 % up to the highest level {s_max:g}; the "
            "surface is flat at the bound: raise max_severity (--max-severity) to rank them"
        )
    ok = np.isfinite(y)
    Xo, yo = X[ok], y[ok]
    kind, kn = _choose_kind(Xo, cfg.model)
    notes += [f"s50: {n}" for n in kn]
    terms = _terms(X.shape[1], kind)
    if yo.size == 0 or np.ptp(yo) == 0.0 or kind == "constant":
        c = float(yo.mean()) if yo.size else math.nan
        model = FittedModel(
            "s50", "constant", [], np.zeros(1), "identity", "constant (mean s50)", int(ok.sum()),
            names, constant=c,
        )  # fmt: skip
        return S50Surface(model, s_min, s_max, n_above, n_below, notes)
    res = sm.OLS(yo, _matrix(Xo, terms)).fit()
    r2 = float(res.rsquared) if np.isfinite(res.rsquared) else None
    model = FittedModel(
        "s50", kind, terms, np.asarray(res.params, np.float64), "identity",
        f"OLS of s50 ({kind})", int(ok.sum()), names, r2=r2,
    )  # fmt: skip
    return S50Surface(model, s_min, s_max, n_above, n_below, notes)


def recommend_s50(
    surface: S50Surface,
    cfg: DoeConfig,
    design_coded,
    seed: int = 0,
    points: pd.DataFrame | None = None,
) -> Recommendation:
    """Recommended gains by :data:`S50_RULE`: the candidate (as :func:`recommend`'s) with
    the largest predicted s50. With a flat surface, the design point of ``points`` with
    the largest s50 (then the largest lower bound), or the centre without ``points``.
    ``predicted`` holds ``s50``; ``p_max`` is the largest predicted s50 over the
    candidates."""
    k = len(cfg.factors)
    Xd = np.atleast_2d(np.asarray(design_coded, np.float64))
    C = np.vstack([candidates(k, cfg.candidates, seed), Xd, np.zeros((1, k))])
    m = surface.model
    pred = m.predict(C)
    notes: list[str] = []
    if m.flat and points is not None and len(points):
        obs = points[[f"x_{f}" for f in cfg.factor_names]].to_numpy(np.float64)
        s50 = np.nan_to_num(points["s50"].to_numpy(float), nan=-np.inf)
        lo = np.nan_to_num(points["s50_lo"].to_numpy(float), nan=-np.inf)
        i = int(np.lexsort((-lo, -s50))[0])
        best = obs[i]
        notes.append(
            "the s50 surface is flat (too few points, or every s50 equal): recommended "
            f"the design point with the largest s50, {points['name'].iloc[i]}"
        )
    elif m.flat:
        best = np.zeros(k)
        notes.append("the s50 surface is flat: recommended the centre of the ranges")
    else:
        best = C[int(np.argmax(pred))]
    p_max = float(np.max(pred)) if np.isfinite(pred).any() else math.nan
    if math.isfinite(p_max) and p_max > surface.s_max:
        notes.append(
            f"the largest predicted s50 ({p_max:.3g}) lies above the highest tested level "
            f"({surface.s_max:g}): an extrapolation; raise max_severity to measure it"
        )

    def predict(X):
        return {"s50": float(m.predict(X)[0])}

    return _recommendation_at(cfg, best, predict, p_max, len(C), len(C), notes)


# --------------------------------------------------------------------------- trade-off


def nondominated(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """True where no other finite pair is <= in both and < in one (minimizing both)."""
    ok = np.isfinite(a) & np.isfinite(b)
    front = np.zeros(a.shape, bool)
    for i in np.flatnonzero(ok):
        dom = ok & (a <= a[i]) & (b <= b[i]) & ((a < a[i]) | (b < b[i]))
        front[i] = not dom.any()
    return front


def pareto_front(points: pd.DataFrame, refs: Mapping[str, float] | None = None) -> pd.DataFrame:
    """Per point: ``foot_error`` (mean of the normalized foot z position and velocity
    errors), ``body_error`` (mean of the normalized CoM and ZMP errors) and ``pareto``
    (True where no other point is at least as good in both and better in one).

    Normalized: divided by ``refs`` (default: the median over the points).
    """
    P = points.copy()

    def comp(cols):
        parts = []
        for c in cols:
            v = P[c].to_numpy(np.float64)
            ref = (refs or {}).get(c)
            if ref is None or not ref > 0:
                fin = v[np.isfinite(v) & (v > 0)]
                ref = float(np.median(fin)) if fin.size else math.nan
            parts.append(v / ref)
        return np.mean(parts, axis=0)

    P["foot_error"] = comp(FOOT_RESPONSES)
    P["body_error"] = comp(BODY_RESPONSES)
    P["pareto"] = nondominated(P["foot_error"].to_numpy(), P["body_error"].to_numpy())
    return P


def _has_trade_off(surface: Surface) -> bool:
    return all(r in surface.errors for r in (*FOOT_RESPONSES, *BODY_RESPONSES))


def model_front(surface: Surface, cfg: DoeConfig, seed: int) -> pd.DataFrame:
    """Predicted Pareto front over the candidates within the success tolerance."""
    if not _has_trade_off(surface):
        return pd.DataFrame(columns=["foot_error", "body_error"])
    C = candidates(len(cfg.factors), min(cfg.candidates, 2048), seed)
    p = surface.success.predict(C)
    C = C[p >= p.max() - cfg.success_tolerance - 1e-12]
    foot = np.mean([surface.errors[r].predict(C) / surface.refs[r] for r in FOOT_RESPONSES], axis=0)
    body = np.mean([surface.errors[r].predict(C) / surface.refs[r] for r in BODY_RESPONSES], axis=0)
    df = pd.DataFrame({"foot_error": foot, "body_error": body})
    return df[nondominated(foot, body)].sort_values("foot_error")


def trade_off_point(surface: Surface, predicted: Mapping[str, float]) -> tuple[float, float]:
    """``(foot_error, body_error)`` of predicted errors (a `Recommendation`'s), normalized
    as :func:`model_front`'s; NaN when a response of the trade-off is not modelled."""
    if not _has_trade_off(surface):
        return (math.nan, math.nan)
    return (
        float(np.mean([predicted[r] / surface.refs[r] for r in FOOT_RESPONSES])),
        float(np.mean([predicted[r] / surface.refs[r] for r in BODY_RESPONSES])),
    )
