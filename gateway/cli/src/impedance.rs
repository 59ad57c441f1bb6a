//! `gateway impedance --stiffness K --damping D [--duration S]`: hold a virtual spring–damper
//! around the start position with friction compensation none, model or observer (the model
//! fitted to the observer's estimate over a short free sinusoid first). On the embedded sim
//! the joint is pushed (`--disturbance`, by default [`default_push`]: a ramp to break it
//! away, then a sinusoid) and the run is scored: apparent stiffness, damping and friction, the felt
//! breakaway torque, and the deviation from the commanded spring–damper.

use anyhow::bail;
use canjoint_gateway::controller::Compensation;
#[cfg(feature = "sim")]
use canjoint_gateway::experiment::default_push;
use canjoint_gateway::experiment::{
    FrictionLearning, impedance_spec, learn_friction, run_impedance, score_impedance,
};
use canjoint_gateway::impedance::Impedance;
use canjoint_gateway::metrics::ImpedanceMetrics;
use clap::Args;
use serde_json::json;

use crate::args::Cli;
use crate::experiment::{
    ExperimentArgs, Outputs, bench, check_experiment_duration, check_range, ensure_friction_model,
    finish, parameters_json, print_per_node, print_run_json, timing_line,
};
use crate::progress::Progress;

/// Arguments of `impedance`.
#[derive(Debug, Clone, Args)]
pub struct ImpedanceArgs {
    /// Stiffness of the virtual spring, N·m/rad.
    #[arg(long)]
    pub stiffness: f64,
    /// Damping of the virtual damper, N·m·s/rad.
    #[arg(long)]
    pub damping: f64,
    /// Run length, s.
    #[arg(long, default_value_t = 12.0)]
    pub duration: f64,
    /// `--compensation observer`: amplitude of the free sinusoid the observer learns the
    /// friction on, rad (nothing may push the joint meanwhile).
    #[arg(long, default_value_t = FrictionLearning::default().amplitude_rad)]
    pub learn_amplitude: f64,
    /// `--compensation observer`: its frequency, Hz.
    #[arg(long, default_value_t = FrictionLearning::default().frequency_hz)]
    pub learn_frequency: f64,
    /// Identify the model on the embedded sim's plain joint (cold), then hold the joint as it
    /// is after a while of work: 40 K warm, worn, with friction ripple over the angle. The
    /// observer learns on that joint.
    #[arg(long)]
    pub realistic: bool,
    #[command(flatten)]
    pub exp: ExperimentArgs,
}

/// Learn the friction if asked, hold the spring–damper, and report.
pub fn run(cli: &Cli, args: &ImpedanceArgs) -> anyhow::Result<()> {
    let law = Impedance::new(args.stiffness, args.damping).map_err(|e| {
        anyhow::anyhow!(
            "--stiffness {} / --damping {}: {e}",
            args.stiffness,
            args.damping
        )
    })?;
    check_experiment_duration(args.duration)?;
    check_range("--learn-amplitude", args.learn_amplitude, 1e-3, 3.0, "rad")?;
    check_range("--learn-frequency", args.learn_frequency, 0.05, 5.0, "Hz")?;
    if args.exp.compensation == Compensation::ModelObserver {
        bail!(
            "--compensation model+observer: under impedance the observer's residual would hold the push as well as the friction; use none, model or observer"
        );
    }
    let mut bench = bench(cli, &args.exp, true)?;
    if bench.node_ids.len() != 1 || bench.config.arm.is_some() {
        bail!("impedance holds one joint: give one --node (not an arm)");
    }
    if args.realistic && !bench.is_sim() {
        bail!(
            "impedance --realistic on {}: the realistic joint is the embedded sim's",
            bench.bus
        );
    }
    // Gains the loop cannot render are refused before anything moves, the learning included.
    bench.check(&impedance_spec(
        &bench,
        law,
        args.duration,
        Compensation::None,
    ))?;
    // `model` is identified once, on the plain joint, like a model identified in the past.
    ensure_friction_model(&mut bench, args.exp.compensation)?;
    #[cfg(feature = "sim")]
    {
        bench.options.sim.realistic = args.realistic;
    }
    let k_mu_per_s = bench.config.control.k_mu_per_s;
    let mut learned = None;
    if args.exp.compensation == Compensation::Observer {
        let learning = FrictionLearning {
            amplitude_rad: args.learn_amplitude,
            frequency_hz: args.learn_frequency,
            ..FrictionLearning::default()
        };
        // Nothing pushes while the observer learns.
        #[cfg_attr(not(feature = "sim"), allow(unused_mut))]
        let mut free = bench.clone();
        #[cfg(feature = "sim")]
        free.options.sim.disturbance.clear();
        let mut progress = Progress::new("learn", learning.duration_s, !args.exp.quiet);
        let found = learn_friction(&free, &learning, k_mu_per_s, &mut |t| progress.update(t))?;
        progress.finish("done");
        eprintln!(
            "friction learned from the observer over {} samples: F_c = {:.3} N·m, F_v = {:.3} N·m·s/rad",
            found.samples, found.model.coulomb_nm, found.model.viscous_nm_s_per_rad
        );
        bench.config.friction_model = Some(found.model);
        learned = Some(found);
    }
    #[cfg(feature = "sim")]
    if bench.is_sim() && bench.options.sim.disturbance.is_empty() {
        bench.options.sim.disturbance = default_push();
    }
    let applied = match args.exp.compensation {
        Compensation::None => Compensation::None,
        _ => Compensation::Model,
    };
    let outputs = Outputs::open(&args.exp, bench.is_sim())?;
    let mut progress = Progress::new("impedance", args.duration, !args.exp.quiet);
    let result = run_impedance(
        &bench,
        law,
        args.duration,
        applied,
        outputs.csv.as_ref(),
        &mut |t| progress.update(t),
    )?;
    progress.finish(if result.fault.is_none() {
        "done"
    } else {
        "stopped"
    });
    let node = bench.first_node();
    let rows = result.rows_of(node);
    let scored = score_impedance(&bench, node, &rows, law);
    let title = format!(
        "impedance K = {} N·m/rad, D = {} N·m·s/rad, compensation {}",
        args.stiffness,
        args.damping,
        args.exp.compensation.as_str()
    );
    outputs.finish(&title, &result.rows)?;
    let metrics = vec![(node, scored.as_ref().ok().copied())];
    if args.exp.json {
        let mut params = parameters_json(&bench, &args.exp);
        params["stiffness_nm_per_rad"] = json!(args.stiffness);
        params["damping_nm_s_per_rad"] = json!(args.damping);
        params["duration_s"] = json!(args.duration);
        params["realistic"] = json!(args.realistic);
        params["friction_model"] = json!(bench.config.friction_model);
        params["learned_friction"] = json!(learned);
        #[cfg(feature = "sim")]
        {
            params["disturbance"] = json!(bench.options.sim.disturbance);
        }
        print_run_json("impedance", params, &metrics, &result);
    } else {
        outln!(
            "impedance K = {} N·m/rad, D = {} N·m·s/rad for {} s on {} (compensation {})",
            args.stiffness,
            args.damping,
            args.duration,
            bench.bus_names(),
            args.exp.compensation
        );
        match &scored {
            Ok(_) => print_per_node(&metrics, |m| print_impedance_metrics(m, &law)),
            Err(e) => outln!("  not scored: {e}"),
        }
        outln!("  {}", timing_line(&result));
    }
    finish(&result)
}

/// The text lines of an impedance run's metrics.
pub fn print_impedance_metrics(m: &ImpedanceMetrics, law: &Impedance) {
    outln!(
        "  apparent stiffness {:.2} N·m/rad ({:+.1} % of the command)   damping {:.2} N·m·s/rad   friction felt while moving {:.3} N·m",
        m.stiffness_nm_per_rad,
        100.0 * (m.stiffness_nm_per_rad / law.stiffness_nm_per_rad - 1.0),
        m.damping_nm_s_per_rad,
        m.friction_nm
    );
    outln!(
        "  breakaway felt {}   deviation from the commanded spring–damper: RMS {:.5} rad, max {:.5} rad (largest displacement {:.4} rad)",
        m.breakaway_nm.map_or(
            "not measured (not pushed from rest)".to_owned(),
            |b| format!("{b:.3} N·m")
        ),
        m.rms_deviation_rad,
        m.max_abs_deviation_rad,
        m.max_abs_displacement_rad
    );
}
