//! A moteus drive on the embedded simulated joint, in virtual time, over CAN FD: the
//! paper's high sinusoid tracks, the observer's compensation halves the velocity error in the
//! gateway's loop and in the drive's own, and its friction estimate follows the plant's.

mod sim_bench;

use canjoint_gateway::controller::Compensation;
use canjoint_gateway::experiment::LoopOwner;
use canjoint_gateway::metrics::rms;
use canjoint_protocol::DriveProtocol;

/// RMS velocity error, rad/s, and the friction estimate's RMS error against the plant's as a
/// fraction of the plant's RMS friction, of one run past its first second.
fn run(owner: LoopOwner) -> (f64, f64) {
    let bench = sim_bench::bench(DriveProtocol::Moteus);
    let spec = sim_bench::run_spec("moteus", owner, sim_bench::HIGH_SINE, 4.0);
    let result = bench.run(&spec, None, &mut |_| {}).expect("the run starts");
    assert!(result.fault.is_none(), "{owner:?}: {:?}", result.fault);
    let rows: Vec<_> = result
        .rows_of(1)
        .into_iter()
        .filter(|r| r.t_s > 1.0)
        .collect();
    assert!(rows.len() > 2900, "{} rows", rows.len());
    let vel: Vec<f64> = rows.iter().map(|r| r.qd_rad_s - r.qd_ref_rad_s).collect();
    let friction: Vec<f64> = rows
        .iter()
        .map(|r| r.friction_est_nm - r.friction_true_nm)
        .collect();
    let truth: Vec<f64> = rows.iter().map(|r| r.friction_true_nm).collect();
    (rms(&vel), rms(&friction) / rms(&truth))
}

#[test]
fn a_moteus_joint_tracks_and_the_observer_compensates_in_either_loop() {
    let (none_vel, _) = run(LoopOwner::Gateway(Compensation::None));
    let (observer_vel, observer_friction) = run(LoopOwner::Gateway(Compensation::Observer));
    let (drive_vel, drive_friction) = run(LoopOwner::Drive(Compensation::Observer));
    eprintln!(
        "moteus high sine, RMS velocity error: none {none_vel:.4}, observer {observer_vel:.4}, \
         drive+observer {drive_vel:.4} rad/s; friction estimate RMS error {observer_friction:.3} / \
         {drive_friction:.3} of the plant's"
    );
    assert!(
        observer_vel < 0.6 * none_vel,
        "{observer_vel} vs {none_vel}"
    );
    assert!(drive_vel < 0.6 * none_vel, "{drive_vel} vs {none_vel}");
    // The paper's normalised RMSE on its high sinusoid is about a fifth of the friction.
    assert!(
        observer_friction < 0.3 && drive_friction < 0.3,
        "{observer_friction}, {drive_friction}"
    );
}
