//! `catchds repro fig3` and `catchds repro timing-grid`: the paper's Fig. 3 experiment
//! (Kim, Gribovskaya & Billard 2010) — a 7-D SEDS DS and a DMP, trained on the shipped
//! catching demonstrations, timed by the same controller (Eq. 2–9) while the target jumps
//! twice, in space and in wanted arrival time — and the timing accuracy over a grid of wanted
//! durations with random target jumps.

use catchds_robot::stats::quantile;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use catchds_controller::learning::hausdorff;
use catchds_controller::learning::{Components, SedsParams, fit};
use catchds_controller::learning::{Demos, Table};
use catchds_controller::timing::{Dmp, DmpParams};
use catchds_controller::timing::{TimedDs, TimedModel, TimingController, TimingLaw, TimingParams};
use catchds_robot::rng::Rng;
use nalgebra::SVector;
use serde::Serialize;

use catchds::plot;

/// ξ = [x; o; ρ].
pub type Xi = SVector<f64, 7>;

use catchds::models::MAX_RATE;

/// Default demonstration file (`catchds record demos --count 40 --seed 2010`).
pub const DEFAULT_DEMOS: &str = "data/catch_demos.csv";

/// Models of the experiment.
pub struct Models {
    /// The SEDS DS, translated to any goal.
    pub ds: TimedDs<7>,
    /// The DMP.
    pub dmp: Dmp<7>,
    /// The demonstrations (absolute coordinates).
    pub demos: Demos,
}

/// Trains the 7-D SEDS DS (on the demonstrations relative to their targets) and the DMP.
pub fn train(demos_path: &Path, k: usize, seed: u64) -> anyhow::Result<Models> {
    if let Some(why) = catchds::models::not_here(demos_path) {
        bail!(
            "{} is {why}, or make it with `catchds record demos`",
            demos_path.display()
        );
    }
    let demos = Demos::read_csv(demos_path).with_context(|| {
        format!(
            "reading {} (make it with `catchds record demos`)",
            demos_path.display()
        )
    })?;
    if demos.dim() != 7 {
        bail!(
            "{} has {} state columns; the catching state ξ = [x; o; ρ] has 7",
            demos_path.display(),
            demos.dim()
        );
    }
    let rel = demos.relative_to_end();
    let params = SedsParams {
        components: Components::Fixed(k),
        seed,
        max_rate: Some(MAX_RATE),
        ..SedsParams::default()
    };
    let (ds, rep) = fit(&rel, &params).context("learning the SEDS DS")?;
    tracing::info!(k = rep.k, vrmse = rep.vrmse, fit_s = rep.fit_s, "SEDS DS learned");
    let dmp = Dmp::<7>::learn(&demos, &DmpParams::default()).context("learning the DMP")?;
    Ok(Models {
        ds: TimedDs::new(&ds)?,
        dmp,
        demos,
    })
}

/// A piecewise-constant wish: from `from_s` on, reach `goal` at total time `wanted_s`.
#[derive(Debug, Clone, Copy)]
pub struct Wish {
    /// When it starts to hold [s from onset].
    pub from_s: f64,
    /// Target ξᵍ.
    pub goal: Xi,
    /// Wanted total duration from onset T \[s\].
    pub wanted_s: f64,
}

/// One simulated motion.
#[derive(Debug, Clone, Default)]
pub struct Run {
    /// Control instants \[s\].
    pub t: Vec<f64>,
    /// ξ at each instant.
    pub xi: Vec<Xi>,
    /// λ in force after each instant.
    pub lambda: Vec<f64>,
    /// First time ‖ξ − ξᵍ_final‖ < ε after the last wish began.
    pub arrival_s: Option<f64>,
    /// ξ after every sub-step Δt' (the path as integrated, for path comparisons).
    pub path: Vec<Xi>,
}

fn wish_at(wishes: &[Wish], t: f64) -> &Wish {
    wishes
        .iter()
        .rev()
        .find(|w| t + 1e-9 >= w.from_s)
        .unwrap_or(&wishes[0])
}

/// Runs a motion under `wishes`, timed (`timed = true`) or at λ ≡ 1, until `until_s`.
pub fn simulate<M: TimedModel<7>>(
    model: &M,
    mut state: M::State,
    wishes: &[Wish],
    params: TimingParams,
    timed: bool,
    until_s: f64,
) -> anyhow::Result<Run> {
    let mut ctl = TimingController::new(params)?;
    let last = wishes.last().context("no wish")?;
    let mut run = Run::default();
    let dt = params.dt;
    let h = params.sub_dt();
    let steps = (until_s / dt).ceil() as usize;
    for i in 0..=steps {
        let t = i as f64 * dt;
        let w = wish_at(wishes, t);
        let x = model.position(&state);
        run.t.push(t);
        run.xi.push(x);
        if run.arrival_s.is_none() && t + 1e-9 >= last.from_s && (x - last.goal).norm() < params.eps {
            run.arrival_s = Some(t);
        }
        let lambda = if timed {
            ctl.update(model, &state, &w.goal, t, w.wanted_s)?.lambda
        } else {
            1.0
        };
        run.lambda.push(lambda);
        for _ in 0..params.substeps {
            model.step(&mut state, &w.goal, lambda, h);
            run.path.push(model.position(&state));
        }
    }
    Ok(run)
}

/// The figures of one row of Fig. 3.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// ‖x − xᵍ‖ of the position part at the wanted arrival time \[m\].
    pub final_error_m: f64,
    /// |arrival time − wanted time| \[s\] (arrival: first ‖ξ − ξᵍ‖ < ε).
    pub arrival_error_s: f64,
    /// Arrival time \[s\] (null if the run ended first).
    pub arrival_s: Option<f64>,
    /// Largest ‖ẍ‖ of the position part, by second differences at the control rate [m/s²].
    pub peak_accel: f64,
    /// [min λ, max λ] over the run.
    pub lambda_range: [f64; 2],
}

/// Row figures of `run` against the final wish.
pub fn row(run: &Run, last: &Wish, run_end_s: f64) -> Row {
    let dt = if run.t.len() > 1 {
        run.t[1] - run.t[0]
    } else {
        0.02
    };
    let i_t = ((last.wanted_s / dt).round() as usize).min(run.xi.len() - 1);
    let pos = |x: &Xi| x.fixed_rows::<3>(0).into_owned();
    let final_error_m = (pos(&run.xi[i_t]) - pos(&last.goal)).norm();
    let mut peak: f64 = 0.0;
    for i in 1..run.xi.len().saturating_sub(1) {
        let a = (pos(&run.xi[i + 1]) - pos(&run.xi[i]) * 2.0 + pos(&run.xi[i - 1])) / (dt * dt);
        peak = peak.max(a.norm());
    }
    let (lo, hi) = run
        .lambda
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &l| {
            (a.min(l), b.max(l))
        });
    Row {
        final_error_m,
        arrival_error_s: (run.arrival_s.unwrap_or(run_end_s) - last.wanted_s).abs(),
        arrival_s: run.arrival_s,
        peak_accel: peak,
        lambda_range: [lo, hi],
    }
}

/// Arguments of `catchds repro fig3`.
#[derive(Debug, clap::Args)]
pub struct Fig3Args {
    /// Catching demonstrations (`demo,t,x,y,z,ox,oy,oz,rho`).
    #[arg(long, value_name = "FILE", default_value = DEFAULT_DEMOS)]
    demos: PathBuf,
    /// Directory for fig3.png, fig3.svg and fig3.json.
    #[arg(long, value_name = "DIR", default_value = "target/repro")]
    out: PathBuf,
    /// Components of the SEDS DS.
    #[arg(long, default_value_t = 6)]
    k: usize,
    /// Seed of the EM initialisation.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print the figures as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// Wanted arrival times at least this far (relative) from both natural durations.
const MIN_RELATIVE_GAP: f64 = 0.25;

fn unit_palm(goal: &mut Xi, o: [f64; 3]) {
    let n = (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
    for i in 0..3 {
        goal[3 + i] = o[i] / n;
    }
}

/// The three targets of the experiment: the end of demonstration 0, then two jumps of
/// 8–11 cm with the palm turned by about 20°.
fn fig3_goals(demos: &Demos) -> (Xi, [Xi; 3]) {
    let d0 = &demos.demos[0];
    let start = Xi::from_column_slice(d0.x.row(0));
    let g0 = Xi::from_column_slice(d0.x.row(d0.len() - 1));
    let mut g1 = g0;
    g1[0] += 0.05;
    g1[1] -= 0.06;
    g1[2] += 0.07;
    unit_palm(&mut g1, [g0[3], g0[4] + 0.3, g0[5] + 0.2]);
    let mut g2 = g1;
    g2[0] -= 0.03;
    g2[1] += 0.08;
    g2[2] -= 0.05;
    unit_palm(&mut g2, [g0[3], g0[4] - 0.2, g0[5] + 0.3]);
    (start, [g0, g1, g2])
}

/// Picks the final wanted time: among candidates in [0.7, 2.5] s at least
/// [`MIN_RELATIVE_GAP`] (relatively) away from every natural arrival time, the one that asks
/// the least change of speed of any model (smallest max |ln(T / natural)|).
fn pick_wanted(natural: &[f64]) -> anyhow::Result<f64> {
    let mut best: Option<(f64, f64)> = None;
    for i in 0..=36 {
        let t = 0.7 + 0.05 * i as f64;
        let gap = natural
            .iter()
            .map(|a| (t - a).abs() / a)
            .fold(f64::INFINITY, f64::min);
        if gap >= MIN_RELATIVE_GAP {
            let effort = natural.iter().map(|a| (t / a).ln().abs()).fold(0.0, f64::max);
            if best.is_none_or(|(e, _)| effort < e) {
                best = Some((effort, t));
            }
        }
    }
    best.map(|(_, t)| t).with_context(|| {
        format!("no wanted time in [0.7, 2.5] s is 25 % away from the natural arrivals {natural:?}")
    })
}

/// The result of `repro fig3`.
#[derive(Debug, Clone, Serialize)]
pub struct Fig3 {
    /// SEDS DS with the timing controller.
    pub ds: Row,
    /// DMP with the timing controller.
    pub dmp: Row,
    /// SEDS DS at λ ≡ 1.
    pub ds_no_timing: Row,
    /// DMP at its learned τ.
    pub dmp_no_timing: Row,
    /// Wanted total durations in force from 0, 0.2 and 0.5 s.
    pub wanted_s: [f64; 3],
    /// Natural arrival times (no timing) of the DS and the DMP under the same jumps.
    pub natural_arrival_s: [f64; 2],
    /// For a fixed target: Hausdorff distance between the timed and the λ ≡ 1 position
    /// paths (every Δt' sub-step, as polylines) of the DS, and of the DMP \[m\].
    pub path_hausdorff_m: [f64; 2],
}

fn positions(run: &Run) -> Table {
    let mut t = Table::new(3);
    for x in std::iter::once(&run.xi[0]).chain(&run.path) {
        t.push(&[x[0], x[1], x[2]]);
    }
    t
}

/// Runs the Fig. 3 experiment on trained models; returns the figures and the runs
/// (timed DS, timed DMP, untimed DS, untimed DMP) and the wishes.
pub fn fig3(models: &Models) -> anyhow::Result<(Fig3, [Run; 4], [Wish; 3])> {
    let params = TimingParams::default();
    let (start, goals) = fig3_goals(&models.demos);
    let jumps = [0.0, 0.2, 0.5];
    let mk = |wanted: [f64; 3]| -> [Wish; 3] {
        [0, 1, 2].map(|i| Wish {
            from_s: jumps[i],
            goal: goals[i],
            wanted_s: wanted[i],
        })
    };
    let horizon = 4.0;
    let probe = mk([1.0; 3]);
    let ds_free = simulate(&models.ds, start, &probe, params, false, horizon)?;
    let dmp_free = simulate(
        &models.dmp,
        models.dmp.start(start),
        &probe,
        params,
        false,
        horizon,
    )?;
    let natural = [
        ds_free
            .arrival_s
            .context("the DS did not reach the final target in 4 s")?,
        dmp_free
            .arrival_s
            .context("the DMP did not reach the final target in 4 s")?,
    ];
    let t2 = pick_wanted(&natural)?;
    let wanted = [t2 + 0.2, t2 - 0.15, t2];
    let wishes = mk(wanted);
    let until = wanted[2].max(natural[0]).max(natural[1]) + 0.3;
    let ds_t = simulate(&models.ds, start, &wishes, params, true, until)?;
    let dmp_t = simulate(&models.dmp, models.dmp.start(start), &wishes, params, true, until)?;
    let ds_n = simulate(&models.ds, start, &wishes, params, false, until)?;
    let dmp_n = simulate(
        &models.dmp,
        models.dmp.start(start),
        &wishes,
        params,
        false,
        until,
    )?;
    let last = &wishes[2];
    // Path invariance: fixed target, wanted 30 % sooner than natural.
    let fixed = |nat: f64| {
        [Wish {
            from_s: 0.0,
            goal: goals[0],
            wanted_s: 0.7 * nat,
        }]
    };
    let ds_nat0 = simulate(&models.ds, start, &fixed(1.0), params, false, horizon)?
        .arrival_s
        .unwrap_or(horizon);
    let dmp_nat0 = simulate(
        &models.dmp,
        models.dmp.start(start),
        &fixed(1.0),
        params,
        false,
        horizon,
    )?
    .arrival_s
    .unwrap_or(horizon);
    let hd = |timed: &Run, free: &Run| hausdorff(&positions(timed), &positions(free));
    // Both runs go on well past their arrivals, so both paths end at the target.
    let ds_path = hd(
        &simulate(&models.ds, start, &fixed(ds_nat0), params, true, ds_nat0 + 1.0)?,
        &simulate(&models.ds, start, &fixed(ds_nat0), params, false, ds_nat0 + 1.0)?,
    );
    let dmp_path = hd(
        &simulate(
            &models.dmp,
            models.dmp.start(start),
            &fixed(dmp_nat0),
            params,
            true,
            dmp_nat0 + 1.0,
        )?,
        &simulate(
            &models.dmp,
            models.dmp.start(start),
            &fixed(dmp_nat0),
            params,
            false,
            dmp_nat0 + 1.0,
        )?,
    );
    let fig = Fig3 {
        ds: row(&ds_t, last, until),
        dmp: row(&dmp_t, last, until),
        ds_no_timing: row(&ds_n, last, until),
        dmp_no_timing: row(&dmp_n, last, until),
        wanted_s: wanted,
        natural_arrival_s: natural,
        path_hausdorff_m: [ds_path, dmp_path],
    };
    Ok((fig, [ds_t, dmp_t, ds_n, dmp_n], wishes))
}

/// `fig3.json` and `repro fig3 --json`.
#[derive(Serialize)]
struct Fig3Report<'a> {
    ds: &'a Row,
    dmp: &'a Row,
    ds_no_timing: &'a Row,
    dmp_no_timing: &'a Row,
    wanted_s: [f64; 3],
    /// Target jump times \[s\].
    jumps_s: [f64; 2],
    natural_arrival_s: PerModel,
    path_hausdorff_m: PerModel,
    kp: f64,
    kd: f64,
}

/// One figure for the DS and for the DMP.
#[derive(Serialize)]
struct PerModel {
    ds: f64,
    dmp: f64,
}

impl PerModel {
    fn of([ds, dmp]: [f64; 2]) -> Self {
        Self { ds, dmp }
    }
}

/// Runs `catchds repro fig3`.
pub fn run_fig3(args: Fig3Args) -> anyhow::Result<()> {
    catchds::outputs::dir("--out", &args.out)?;
    let models = train(&args.demos, args.k, args.seed)?;
    let (fig, runs, wishes) = fig3(&models)?;
    let figure = fig3_figure(&models.demos, &runs, &wishes);
    let svg = args.out.join("fig3.svg");
    let png = args.out.join("fig3.png");
    std::fs::write(&svg, figure.to_svg()).with_context(|| format!("writing {}", svg.display()))?;
    std::fs::write(&png, figure.to_png()?).with_context(|| format!("writing {}", png.display()))?;
    let timing = TimingParams::default();
    let json = catchds::outputs::json(&Fig3Report {
        ds: &fig.ds,
        dmp: &fig.dmp,
        ds_no_timing: &fig.ds_no_timing,
        dmp_no_timing: &fig.dmp_no_timing,
        wanted_s: fig.wanted_s,
        jumps_s: [0.2, 0.5],
        natural_arrival_s: PerModel::of(fig.natural_arrival_s),
        path_hausdorff_m: PerModel::of(fig.path_hausdorff_m),
        kp: timing.kp,
        kd: timing.kd,
    })?;
    std::fs::write(args.out.join("fig3.json"), serde_json::to_string_pretty(&json)?)?;
    if args.json {
        println!("{json}");
    } else {
        println!(
            "Fig. 3: target jumps at 0.2 s and 0.5 s; wanted arrival {:.2} s (natural: DS {:.2} s, DMP {:.2} s)",
            fig.wanted_s[2], fig.natural_arrival_s[0], fig.natural_arrival_s[1]
        );
        println!(
            "{:<15} {:>14} {:>16} {:>16} {:>16}",
            "", "final_error_m", "arrival_error_s", "peak_accel", "lambda_range"
        );
        for (name, r) in [
            ("ds", &fig.ds),
            ("dmp", &fig.dmp),
            ("ds_no_timing", &fig.ds_no_timing),
            ("dmp_no_timing", &fig.dmp_no_timing),
        ] {
            println!(
                "{:<15} {:>14.4} {:>16.3} {:>16.2} {:>7.2} – {:<6.2}",
                name, r.final_error_m, r.arrival_error_s, r.peak_accel, r.lambda_range[0], r.lambda_range[1]
            );
        }
        println!(
            "path with timing vs λ ≡ 1 (fixed target): Hausdorff DS {:.2} mm, DMP {:.2} mm",
            fig.path_hausdorff_m[0] * 1e3,
            fig.path_hausdorff_m[1] * 1e3
        );
        println!("wrote {} and {}", png.display(), svg.display());
    }
    Ok(())
}

/// Arguments of `catchds repro timing-grid`.
#[derive(Debug, clap::Args)]
pub struct TimingGridArgs {
    /// Catching demonstrations.
    #[arg(long, value_name = "FILE", default_value = DEFAULT_DEMOS)]
    demos: PathBuf,
    /// Runs per wanted duration.
    #[arg(long, default_value_t = 20)]
    runs: usize,
    /// Seed of the random starts, targets and jumps.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Components of the SEDS DS.
    #[arg(long, default_value_t = 6)]
    k: usize,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// Distribution of arrival errors.
#[derive(Debug, Clone, Serialize)]
pub struct Distribution {
    runs: usize,
    within_20ms: f64,
    p50_s: f64,
    p95_s: f64,
    max_s: f64,
    per_wanted: Vec<WantedRow>,
}

/// The arrival errors of one wanted duration.
#[derive(Debug, Clone, Serialize)]
struct WantedRow {
    wanted_s: f64,
    within_20ms: f64,
    p95_s: f64,
}

/// `repro timing-grid --json`: per law (`paper`, `scaled`) the DS's and the DMP's errors.
#[derive(Serialize)]
struct TimingGridReport {
    wanted_s: [f64; 2],
    runs_per_wanted: usize,
    #[serde(flatten)]
    laws: std::collections::BTreeMap<&'static str, LawReport>,
}

#[derive(Serialize)]
struct LawReport {
    ds: Distribution,
    dmp: Distribution,
}

fn distribution(errors: &[(f64, f64)]) -> Distribution {
    let mut all: Vec<f64> = errors.iter().map(|e| e.1).collect();
    all.sort_by(f64::total_cmp);
    let mut per = Vec::new();
    let mut wanted: Vec<f64> = errors.iter().map(|e| e.0).collect();
    wanted.dedup();
    for w in wanted {
        let mut e: Vec<f64> = errors.iter().filter(|x| x.0 == w).map(|x| x.1).collect();
        e.sort_by(f64::total_cmp);
        per.push(WantedRow {
            wanted_s: w,
            within_20ms: e.iter().filter(|&&x| x <= 0.02 + 1e-9).count() as f64 / e.len() as f64,
            p95_s: quantile(&e, 0.95),
        });
    }
    Distribution {
        runs: all.len(),
        within_20ms: all.iter().filter(|&&x| x <= 0.02 + 1e-9).count() as f64 / all.len().max(1) as f64,
        p50_s: quantile(&all, 0.5),
        p95_s: quantile(&all, 0.95),
        max_s: all.last().copied().unwrap_or(f64::NAN),
        per_wanted: per,
    }
}

/// Runs `catchds repro timing-grid`: wanted durations T = 0.3, 0.4, …, 1.5 s; per T,
/// `runs` motions from a random demonstration's start toward another's catch point, whose
/// target jumps once, at a random time in [0.05, 0.5 T] s, to a third catch point moved by
/// up to 3 cm; arrival error |arrival − T|. Both update laws run on the same scenarios: the
/// paper's Eq. 5 and the scaled law with onset feed-forward (`TimingLaw::Scaled`).
pub fn run_timing_grid(args: TimingGridArgs) -> anyhow::Result<()> {
    if args.runs == 0 {
        bail!("--runs must be at least 1");
    }
    let models = train(&args.demos, args.k, args.seed)?;
    let laws = [
        ("paper", TimingParams::default()),
        (
            "scaled",
            TimingParams {
                law: TimingLaw::Scaled,
                onset_feedforward: true,
                ..TimingParams::default()
            },
        ),
    ];
    let n = models.demos.demos.len();
    let end = |i: usize| Xi::from_column_slice(models.demos.demos[i].x.row(models.demos.demos[i].len() - 1));
    let pb = if args.json {
        indicatif::ProgressBar::hidden()
    } else {
        catchds::progress::show(indicatif::ProgressBar::new((2 * 13 * args.runs) as u64))
    };
    let mut out = TimingGridReport {
        wanted_s: [0.3, 1.5],
        runs_per_wanted: args.runs,
        laws: std::collections::BTreeMap::new(),
    };
    let mut lines = Vec::new();
    for (law, params) in laws {
        // The same random scenarios for both laws.
        let mut rng = Rng::new(args.seed);
        let mut ds_err = Vec::new();
        let mut dmp_err = Vec::new();
        for ti in 0..13 {
            let wanted = 0.3 + 0.1 * ti as f64;
            for _ in 0..args.runs {
                let start = Xi::from_column_slice(models.demos.demos[rng.below(n)].x.row(0));
                let g0 = end(rng.below(n));
                let mut g1 = end(rng.below(n));
                for j in 0..3 {
                    g1[j] += rng.range(-0.03, 0.03);
                }
                let tj = (rng.range(0.05, 0.5 * wanted) / params.dt).round() * params.dt;
                let wishes = [
                    Wish {
                        from_s: 0.0,
                        goal: g0,
                        wanted_s: wanted,
                    },
                    Wish {
                        from_s: tj,
                        goal: g1,
                        wanted_s: wanted,
                    },
                ];
                let until = wanted + 1.0;
                let r = simulate(&models.ds, start, &wishes, params, true, until)?;
                ds_err.push((wanted, (r.arrival_s.unwrap_or(until) - wanted).abs()));
                let r = simulate(&models.dmp, models.dmp.start(start), &wishes, params, true, until)?;
                dmp_err.push((wanted, (r.arrival_s.unwrap_or(until) - wanted).abs()));
                pb.inc(1);
            }
        }
        let (ds, dmp) = (distribution(&ds_err), distribution(&dmp_err));
        for (name, d) in [("ds", &ds), ("dmp", &dmp)] {
            lines.push(format!(
                "{law:<7} {name:<4} {} runs: {:5.1} % within 20 ms; |arrival − T| p50 {:.3} s, p95 {:.3} s, max {:.3} s",
                d.runs,
                100.0 * d.within_20ms,
                d.p50_s,
                d.p95_s,
                d.max_s
            ));
        }
        out.laws.insert(law, LawReport { ds, dmp });
    }
    pb.finish_and_clear();
    if args.json {
        println!("{}", catchds::outputs::json(&out)?);
    } else {
        for l in lines {
            println!("{l}");
        }
    }
    Ok(())
}

/// Fig. 3 as a figure: one panel per dimension of ξ, DS and DMP with and without timing,
/// the demonstrations in light lines, the target as a step line, the jumps and the wanted
/// arrival marked.
fn fig3_figure(demos: &Demos, runs: &[Run; 4], wishes: &[Wish; 3]) -> plot::Figure {
    use plot::{Color, Figure, Legend, Panel, RefLine, Series};
    let names = [
        "x [m]",
        "y [m]",
        "z [m]",
        "ox",
        "oy",
        "oz",
        "ρ (1 open, 0 closed)",
    ];
    let end = runs[0].t.last().copied().unwrap_or(1.0);
    let blue = plot::palette(0);
    let red = plot::palette(3);
    let green = plot::palette(2);
    let mut fig = Figure::new(format!(
        "Fig. 3: target jumps at 0.2 s and 0.5 s, wanted arrival {:.2} s (kp = 0.5, kd = 0.001)",
        wishes[2].wanted_s
    ))
    .columns(2)
    .size(1600, 1400);
    for j in 0..7 {
        let mut panel = Panel::new(names[j]).xlabel("t [s]");
        for (k, demo) in demos.demos.iter().enumerate() {
            let pts: Vec<(f64, f64)> = demo
                .t
                .iter()
                .zip(demo.x.rows())
                .map(|(t, r)| (*t, r[j]))
                .collect();
            let mut s = Series::new(pts, plot::Color::GREY).alpha(0.35).width(1.0);
            if k == 0 {
                s = s.label("demonstrations");
            }
            panel = panel.series(s);
        }
        let mut target = Vec::new();
        for (i, w) in wishes.iter().enumerate() {
            let to = wishes.get(i + 1).map_or(end, |n| n.from_s);
            target.push((w.from_s, w.goal[j]));
            target.push((to, w.goal[j]));
        }
        panel = panel.series(Series::new(target, green).width(2.0).dashed().label("target"));
        let series = [
            (&runs[0], blue, false, "DS, timed"),
            (&runs[1], red, false, "DMP, timed"),
            (&runs[2], blue, true, "DS, λ = 1"),
            (&runs[3], red, true, "DMP, original τ"),
        ];
        for (run, color, dashed, label) in series {
            let pts: Vec<(f64, f64)> = run.t.iter().zip(&run.xi).map(|(t, x)| (*t, x[j])).collect();
            let mut s = Series::new(pts, color)
                .width(if dashed { 1.5 } else { 2.2 })
                .label(label);
            if dashed {
                s = s.dashed().alpha(0.8);
            }
            panel = panel.series(s);
        }
        panel = panel
            .vline(RefLine::new(0.2, plot::Color::DARK_GREY).label("target jumps"))
            .vline(RefLine::new(0.5, plot::Color::DARK_GREY).label("target jumps"))
            .vline(RefLine::new(wishes[2].wanted_s, Color::rgb(0, 0, 0)).label("wanted arrival"))
            .x_range(0.0, end);
        if j != 0 {
            panel = panel.legend(Legend::Hidden);
        }
        fig = fig.panel(panel);
    }
    fig
}
