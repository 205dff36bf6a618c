"""Design of experiments over the HAC admittance gains (``mjx-landing doe``).

The factors are HAC gains (``b1``-``b3``, ``k1``-``k3`` and optionally ``m1``-``m3``:
the z, roll and pitch diagonals of B_d, K_d and M_d, see :mod:`mjx_landing.config.gains`),
coded in log units within the ranges of a TOML file (default :func:`default_config`,
``sweeps/doe.toml``, the span of Table I): ``x = -1`` at the low end, ``+1`` at the high
end, ``0`` at the geometric mean. Designs come from maintained libraries, never
hand-written: ``scipy.stats.qmc`` (``lhs``, ``sobol``) and ``pyDOE3`` (``factorial``,
``fracfact``, ``ccd``), all seeded.

Every design point is an inline gain set (``p000``, ``p001``, ...) of one
:class:`mjx_landing.campaign.SweepSpec`, so that every point walks the same paired
terrains and the run is chunked, resumable and shows progress
(:func:`mjx_landing.campaign.run_sweep`, folder ``DIR/design``). The responses per point
are the success ratio (Wilson interval) and the means over its successful rollouts of
the foot z position and velocity errors, the CoM and ZMP errors and the peak impact
force. The analysis fits a binomial logit GLM for success and quadratic OLS models of
the log errors in the coded factors, draws main-effect, interaction and Pareto plots,
recommends gains (rule: :data:`SCALARIZATION`) and confirms them against Table I's
``proposed`` set on fresh terrains (folder ``DIR/confirm``): paired exact McNemar test
of success and paired Wilcoxon signed-rank tests of the errors.

With ``response = "s50"`` (``--response s50``) the response is the robustness margin of
`mjx_landing.analysis.margin`: both sweeps walk every terrain at K severity levels (the
ladder of ``mjx-landing margin``, `mjx_landing.analysis.margin.severity_ladder`), each
point's s50 comes with a terrain-bootstrap interval (:func:`point_s50`), an OLS surface
of s50 is fitted (:func:`fit_s50_surface`), the recommendation maximizes the predicted
s50 (rule: :data:`S50_RULE`) and the confirmation reports the paired s50 difference of
``best`` and ``proposed`` (:func:`compare_confirmation_s50`). That is the response when
success at severity 1 saturates (every design rollout succeeding, all points equal).

Files in ``--out DIR``: ``design/`` and ``confirm/`` (sweep folders, resumable),
``doe.parquet`` (the design's results, one row per point and rollout, with ``point``,
gains ``m1``..``k3`` and coded factors ``x_<gain>``), ``design.csv`` (the points),
``responses.csv`` (per-point responses and the Pareto flag), ``best_gains.toml`` (a
gain file, `mjx_landing.config.gains.write_gain_file`, for ``mjx-landing table2
--gains``), ``confirm.csv``, ``doe.json`` (summary), ``doe.md`` and its PNG plots
(``doe_main_effects.png``, ``doe_interactions_*.png``, ``doe_pareto.png``; with s50
``doe_s50.png`` and ``doe_interactions_s50.png``). With s50, ``doe.parquet`` adds the
column ``level`` (the row's severity level) and ``responses.csv`` holds the per-point s50
(``s50``, ``s50_lo``, ``s50_hi``, ``method``, ``censored``).

Modules: `config` (the config file and its checks), `design` (coding, designs and their
sweeps), `responses` (the result tables: per-point responses, the confirmation's paired
tests), `fit` (response surfaces, the recommendation, the trade-off), `plots`, `report`
(``doe.md``) and `run` (`run_doe`, the stages of a run). The package imports neither JAX
nor MuJoCo; its command line (`mjx_landing.cli.doe`) imports the simulator
(:mod:`mjx_landing.sim.runner`) only after every argument has been checked.

Config file (TOML; unknown keys are rejected):

==================== ===================================================================
key                  meaning
==================== ===================================================================
``name``             str, optional: label (default: the file stem)
``description``      str, optional
``terrain``          terrain preset name or .toml path (default ``exp2``; ``--terrain``)
``variant``          ``FF+HAC`` or ``HS+HAC`` (default ``HS+HAC``; ``--variant``)
``heel_angle_deg``   heel-strike angle of HS variants, 0..18 (default 5)
``steps``            walking steps per rollout (default 10)
``[factors]``        ``gain = [lo, hi]`` with 0 < lo < hi, gains from m1..m3, b1..b3, k1..k3
``[fixed]``          ``gain = value`` for gains that are not factors (default: ``proposed``)
``[design]``         ``levels`` (factorial, >= 2, default 2), ``center_points`` (0 or 1,
                     default 1; factorial, fracfact and ccd), ``resolution`` (fracfact,
                     >= 3, default 5), ``ccd_face`` (``faced`` or ``inscribed``)
``[analysis]``       ``model`` (``auto``, ``quadratic``, ``pure-quadratic``,
                     ``interaction``, ``linear``), ``success_tolerance`` (0..1, default
                     0.02), ``candidates`` (default 4096), ``ridge_alpha`` (default 0.05),
                     ``[analysis.weights]`` (response = weight >= 0; unlisted
                     responses keep :data:`DEFAULT_WEIGHTS`); ``response``
                     (``errors`` or ``s50``, default ``errors``; ``--response``),
                     ``levels`` (severity levels K of the s50 ladder, 2..64, default 6;
                     ``--levels``), ``max_severity`` (its highest level, (0, 10],
                     default 3.5; ``--max-severity``)
``[confirm]``        ``seed_offset`` (int > 0, default 1000): confirmation terrains use
                     seed ``--seed + seed_offset``
==================== ===================================================================
"""

from mjx_landing.tuning.doe.config import (
    DEFAULT_WEIGHTS,
    GAIN_KEYS,
    MODEL_KINDS,
    RESPONSE_KINDS,
    RESPONSES,
    DoeConfig,
    Factor,
    config_from_dict,
    default_config,
    load_config,
)
from mjx_landing.tuning.doe.design import (
    DESIGNS,
    check_count,
    check_design,
    chunk_size_for,
    coded_to_gains,
    confirm_spec,
    design_spec,
    gains_to_coded,
    ladder_experiments,
    make_design,
    point_names,
)
from mjx_landing.tuning.doe.fit import (
    S50_RULE,
    SCALARIZATION,
    FittedModel,
    Recommendation,
    S50Surface,
    Surface,
    fit_s50_surface,
    fit_surface,
    pareto_front,
    recommend,
    recommend_s50,
)
from mjx_landing.tuning.doe.responses import (
    S50_N_BOOT,
    ConfirmResult,
    S50Confirm,
    compare_confirmation,
    compare_confirmation_s50,
    design_results,
    margin_rows,
    point_responses,
    point_s50,
)
from mjx_landing.tuning.doe.run import DoeResult, run_doe, stage_chunk_size

__all__ = [
    "DEFAULT_WEIGHTS",
    "DESIGNS",
    "GAIN_KEYS",
    "MODEL_KINDS",
    "RESPONSES",
    "RESPONSE_KINDS",
    "S50_N_BOOT",
    "S50_RULE",
    "SCALARIZATION",
    "ConfirmResult",
    "DoeConfig",
    "DoeResult",
    "Factor",
    "FittedModel",
    "Recommendation",
    "S50Confirm",
    "S50Surface",
    "Surface",
    "check_count",
    "check_design",
    "chunk_size_for",
    "coded_to_gains",
    "compare_confirmation",
    "compare_confirmation_s50",
    "config_from_dict",
    "confirm_spec",
    "default_config",
    "design_results",
    "design_spec",
    "fit_s50_surface",
    "fit_surface",
    "gains_to_coded",
    "ladder_experiments",
    "load_config",
    "make_design",
    "margin_rows",
    "pareto_front",
    "point_names",
    "point_responses",
    "point_s50",
    "recommend",
    "recommend_s50",
    "run_doe",
    "stage_chunk_size",
]
