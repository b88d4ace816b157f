//! The run's figures, drawn from its signals: per robot the paper's plots (height against its
//! TAPS target, velocity against the command and the estimate, each applied force against its
//! estimate, the TAPS margin, gait period and CBF distance), and the rod's joint gap and hand
//! force.

use crate::plots::{PlotError, Series, stacked};
use nalgebra::{Vector2, Vector3};
use std::path::Path;
use tandem_follower::port::Telemetry;

/// A robot's signals over time, for its figures: (time [s], value).
#[derive(Debug, Default)]
pub struct RobotPlot {
    height: Vec<(f64, f64)>,
    target_height: Vec<(f64, f64)>,
    velocity: [Vec<(f64, f64)>; 2],
    estimated_velocity: [Vec<(f64, f64)>; 2],
    commanded_velocity: [Vec<(f64, f64)>; 2],
    force: [Vec<(f64, f64)>; 3],
    estimated_force: [Vec<(f64, f64)>; 3],
    feet: Vec<(f64, f64)>,
    stability_margin: Vec<(f64, f64)>,
    gait_period: Vec<(f64, f64)>,
    obstacle_distance: Vec<(f64, f64)>,
}

impl RobotPlot {
    /// The ground truth at `t`: trunk height [m], horizontal velocity and the command turned
    /// into the world frame (G) [m/s], the applied force (G) [N], the feet's normal-force sum [N].
    pub fn truth(
        &mut self,
        t: f64,
        height_m: f64,
        velocity: &Vector3<f64>,
        commanded: &Vector2<f64>,
        force: &Vector3<f64>,
        feet_n: f64,
    ) {
        self.height.push((t, height_m));
        for k in 0..2 {
            self.velocity[k].push((t, velocity[k]));
            self.commanded_velocity[k].push((t, commanded[k]));
        }
        for k in 0..3 {
            self.force[k].push((t, force[k]));
        }
        self.feet.push((t, feet_n));
    }

    /// The controller's view at `t`.
    pub fn estimate(&mut self, t: f64, telemetry: &Telemetry) {
        for k in 0..3 {
            self.estimated_force[k].push((t, telemetry.base_force[k]));
        }
        for k in 0..2 {
            self.estimated_velocity[k].push((t, telemetry.velocity[k]));
        }
        self.target_height.push((t, telemetry.target_height_m));
        self.stability_margin.push((t, telemetry.stability_margin_m));
        self.gait_period.push((t, telemetry.gait_period_s));
        if telemetry.obstacle_distance_m.is_finite() {
            self.obstacle_distance.push((t, telemetry.obstacle_distance_m));
        }
    }
}

/// The rod's signals: its largest joint gap [m] and the largest hand force so far [N].
#[derive(Debug, Default)]
pub struct RodPlot {
    /// (time [s], gap [m]).
    pub gap: Vec<(f64, f64)>,
    /// (time [s], force [N]).
    pub hand: Vec<(f64, f64)>,
}

/// Writes each robot's figures (`NAME_base.svg`, `NAME_forces.svg`, and
/// `NAME_compliance.svg` for a follower) and the rod's (`rod.svg`) into `dir`.
pub fn write(dir: &Path, robots: &[(&str, &RobotPlot)], rod: &RodPlot) -> Result<(), PlotError> {
    let (gap, hand) = (&rod.gap, &rod.hand);
    for &(name, p) in robots {
        // The paper's figures: height against its TAPS target, the velocity response against
        // the command, each applied force against its estimate.
        stacked(
            &dir.join(format!("{name}_base.svg")),
            &format!("{name}: trunk"),
            &[
                (
                    "height [m]",
                    vec![Series::new("z", &p.height), Series::new("z target", &p.target_height)],
                ),
                (
                    "velocity x (G) [m/s]",
                    vec![
                        Series::new("v_x", &p.velocity[0]),
                        Series::new("v̂_x estimated", &p.estimated_velocity[0]),
                        Series::new("v_x commanded", &p.commanded_velocity[0]),
                    ],
                ),
                (
                    "velocity y (G) [m/s]",
                    vec![
                        Series::new("v_y", &p.velocity[1]),
                        Series::new("v̂_y estimated", &p.estimated_velocity[1]),
                        Series::new("v_y commanded", &p.commanded_velocity[1]),
                    ],
                ),
            ],
        )?;
        let axis = |k: usize, label: &'static str| {
            (
                label,
                vec![
                    Series::new("applied", &p.force[k]),
                    Series::new("estimated", &p.estimated_force[k]),
                ],
            )
        };
        stacked(
            &dir.join(format!("{name}_forces.svg")),
            &format!("{name}: external force on the trunk (G), applied and estimated"),
            &[
                axis(0, "F_x [N]"),
                axis(1, "F_y [N]"),
                axis(2, "F_z [N]"),
                ("ground reaction, sum of normals [N]", vec![Series::new("ΣF_n", &p.feet)]),
            ],
        )?;
        if !p.stability_margin.is_empty() {
            let mut panels = vec![
                ("TAPS stability margin h [m]", vec![Series::new("h", &p.stability_margin)]),
                ("gait period t_g [s]", vec![Series::new("t_g", &p.gait_period)]),
            ];
            if !p.obstacle_distance.is_empty() {
                panels.push((
                    "distance to the nearest obstacle [m]",
                    vec![Series::new("d", &p.obstacle_distance)],
                ));
            }
            stacked(
                &dir.join(format!("{name}_compliance.svg")),
                &format!("{name}: TAPS and CBF"),
                &panels,
            )?;
        }
    }
    if !gap.is_empty() {
        let mut panels = vec![("rod joint gap [m]", vec![Series::new("gap", gap)])];
        if !hand.is_empty() {
            panels.push(("largest hand force so far [N]", vec![Series::new("|F_hand|", hand)]));
        }
        stacked(&dir.join("rod.svg"), "rod", &panels)?;
    }
    Ok(())
}
