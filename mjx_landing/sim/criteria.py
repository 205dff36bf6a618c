"""The success criteria of a rollout in words, with their thresholds: what a report
states so that a table says what "success" meant."""

from __future__ import annotations

__all__ = ["success_criteria"]


def success_criteria(rcfg=None) -> dict[str, str]:
    """What each failure mode of a rollout means (`rollout.FAILURE_MODES` and the end of
    the walk), with this configuration's thresholds: the report states them."""
    from mjx_landing.sim import rollout

    r = rcfg or rollout.RolloutConfig()
    return {
        "nan": f"the state becomes non-finite or a joint speed exceeds {r.max_qvel:g} rad/s",
        "fell": f"the pelvis drops below {100 * r.min_height_fraction:g} % of its standing height",
        "tilt": f"the trunk (pelvis or torso) tilts more than {r.max_tilt_deg:g} deg",
        "body_contact": "a body part other than the soles touches the ground",
        "not_still": f"at the end the CoM still moves faster than {r.still_speed:g} m/s",
    }
