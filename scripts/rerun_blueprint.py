"""A Rerun blueprint for one trial of a catchds recording: the 3-D scene large, the timing
(λ, T, T̂) and the approach (ρ, the hand's distance to the ball) beside it, the catcher's
phases and the outcome below, on the trial's own clock (`sim_time`), at its end.

    python scripts/rerun_blueprint.py catchds.rbl --trial throw/seed_3
    rerun throw.rrd catchds.rbl

A trial's tree is `<scene>/seed_<n>` in `demo --record`, `sim/<scene>/seed_<n>` in
`sim --record`, and `live/episode_<n>` in `view --record`.
"""

from __future__ import annotations

import argparse

import rerun.blueprint as rrb


def blueprint(trial: str) -> rrb.Blueprint:
    root = "/" + trial.strip("/")
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(
                name=f"{trial}",
                origin="/",
                contents=[f"+ {root}/**", f"- {root}/robot/joints", f"- {root}/robot/command", "+ /workspace"],
                # Beside and behind the thrower's side of the iCub (root frame: x back, z up).
                eye_controls=rrb.EyeControls3D(position=[-1.3, -1.1, 0.55], look_target=[-0.25, 0.1, 0.05], eye_up=[0, 0, 1]),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="λ, T, T̂ (Eq. 2–6)", contents=[f"+ {root}/timing"]),
                rrb.TimeSeriesView(name="ρ, hand to ball [m]", contents=[f"+ {root}/approach"]),
                rrb.TextLogView(name="phase and outcome", contents=[f"+ {root}/phase", f"+ {root}/outcome"]),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="collapsed", timeline="sim_time", play_state="following"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", help="the .rbl file to write")
    parser.add_argument("--trial", required=True, help="the trial's tree, e.g. throw/seed_3")
    args = parser.parse_args()
    blueprint(args.trial).save("catchds", args.out)
    print(f"wrote {args.out}: `rerun FILE.rrd {args.out}` opens a recording with it")


if __name__ == "__main__":
    main()
