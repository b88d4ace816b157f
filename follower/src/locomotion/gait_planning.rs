//! The gait stage of the tick: the scheduler's clock, TAPS (paper Section IV, Algorithm 1),
//! the footstep rule and swing targets (Section III), and ConvexMPC's problems and plans, from
//! the base estimate and reference to a task for every leg.

use crate::Quadruped;
use crate::compliance::base_planner::BaseReference;
use crate::config::FollowerConfig;
use crate::estimation::BaseEstimate;
use crate::locomotion::footstep::{self, FootstepInput, FootstepParams};
use crate::locomotion::gait::{GaitMode, GaitSchedule, GaitScheduler, LegPhase};
use crate::locomotion::leg_control::LegTask;
use crate::locomotion::mpc::{MpcInput, MpcPlan, MpcRunner, MpcState};
use crate::locomotion::swing::SwingTrajectory;
use crate::locomotion::taps::{self, Nominal, Taps, TapsState};
use nalgebra::{Rotation3, Vector3};
use tandem_shared::robot::{LEG_COUNT, Leg};

/// Leg joint angles (hip, thigh, calf) whose feet set the footstep rule's hip points [rad].
pub const NOMINAL_LEG: [f64; 3] = [0.0, 0.9, -1.8];

/// What the gait stage hands to the whole-body stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegPlan {
    /// Each leg's task: a swing target, or (for stance legs) a placeholder the reactive QP's
    /// force replaces.
    pub tasks: [LegTask; LEG_COUNT],
    /// The MPC's forces for this instant (G) [N].
    pub mpc_forces: [Vector3<f64>; LEG_COUNT],
    /// The height the centre of mass aims for [m].
    pub com_height_m: f64,
    /// TAPS: margin, gait period and base height.
    pub taps: TapsState,
}

#[derive(Debug, Clone, Copy)]
struct SwingState {
    liftoff: Option<Vector3<f64>>,
    target: Vector3<f64>,
}

/// The gait stage.
pub struct GaitPlanning {
    scheduler: GaitScheduler,
    mode: GaitMode,
    start_after_s: f64,
    taps: Taps,
    reach_limited: bool,
    swings: [SwingState; LEG_COUNT],
    nominal_feet: [Vector3<f64>; LEG_COUNT],
    footstep: FootstepParams,
    gravity: f64,
    swing_apex_m: f64,
    mpc_period_s: f64,
    mpc_dt_s: f64,
    next_mpc_s: f64,
    mpc_input: MpcInput,
    plan: MpcPlan,
    plan_start_s: f64,
    mpc_solves: u64,
}

impl GaitPlanning {
    /// The stage for a follower configured by `config` on `model`.
    pub fn new(config: &FollowerConfig, model: &Quadruped) -> Self {
        let m = &config.mpc;
        let nominal =
            Nominal { period_s: config.gait.period_s, height_m: config.control.body_height_m };
        Self {
            scheduler: GaitScheduler::new(config.gait.period_s, config.gait.stance_fraction),
            mode: config.gait.mode,
            start_after_s: config.gait.start_after_s,
            taps: Taps::new(config.taps, nominal),
            reach_limited: false,
            swings: [SwingState { liftoff: None, target: Vector3::zeros() }; LEG_COUNT],
            nominal_feet: Leg::ALL.map(|leg| {
                let foot = model.foot_position(leg, &Vector3::from(NOMINAL_LEG));
                Vector3::new(foot.x, foot.y, 0.0)
            }),
            footstep: config.footstep,
            gravity: model.gravity,
            swing_apex_m: config.swing.apex_m,
            mpc_period_s: m.period_s,
            mpc_dt_s: m.dt_s,
            next_mpc_s: 0.0,
            mpc_input: MpcInput::hold(
                m.horizon,
                MpcState::at_rest(Vector3::zeros(), 0.0),
                [Vector3::zeros(); LEG_COUNT],
            ),
            plan: MpcPlan::empty(m.horizon, m.dt_s),
            plan_start_s: 0.0,
            mpc_solves: 0,
        }
    }

    /// The gait period in force [s].
    pub fn period_s(&self) -> f64 {
        self.scheduler.period_s()
    }

    /// TAPS' state.
    pub fn taps(&self) -> &TapsState {
        self.taps.state()
    }

    /// MPC problems made (solved in lock-step, or posted to the MPC thread).
    pub fn mpc_solves(&self) -> u64 {
        self.mpc_solves
    }

    /// Advances the scheduler by `dt`, `elapsed_s` after the first tick: the configured gait
    /// starts once the compliance does.
    pub fn schedule(&mut self, elapsed_s: f64, dt: f64) -> GaitSchedule {
        if self.mode != GaitMode::Stand && elapsed_s >= self.start_after_s {
            self.scheduler.request(self.mode);
        }
        self.scheduler.step(dt);
        GaitSchedule {
            phases: Leg::ALL.map(|leg| self.scheduler.leg_phase(leg)),
            standing: self.scheduler.mode() == GaitMode::Stand,
        }
    }

    /// The legs' tasks for the estimate and the reference, `elapsed_s` after the first tick;
    /// every MPC period a problem goes to `mpc`.
    pub fn plan(
        &mut self,
        estimate: &BaseEstimate,
        schedule: &GaitSchedule,
        reference: &BaseReference,
        elapsed_s: f64,
        dt: f64,
        mpc: &mut dyn MpcRunner,
    ) -> LegPlan {
        let com = estimate.com;
        let com_velocity = estimate.com_velocity;
        // TAPS and Algorithm 1: the margin of the COM in the polygon of the estimated feet.
        let feet_xy = estimate.state.feet.map(|f| f.xy());
        // Standing, every foot is down all the time: the time-averaged polygon is the feet's
        // own (φ_st = 1), not the trot's.
        let stance_fraction =
            if schedule.standing { 1.0 } else { self.scheduler.stance_fraction() };
        let polygon = taps::polygon(&feet_xy, stance_fraction);
        let taps = *self.taps.update(taps::margin(&polygon, &com.xy()), self.reach_limited, dt);
        self.scheduler.set_period(taps.period_s);
        let body_height = taps.height_m;
        let com_height = body_height + estimate.com_in_base.z;

        // Footsteps and swing targets.
        let (_, swing_duration) = self.scheduler.durations();
        let mut tasks = [LegTask::Stance(Vector3::zeros()); LEG_COUNT];
        let mut reach_limited = false;
        for leg in Leg::ALL {
            let i = leg.index();
            let swing = &mut self.swings[i];
            let foot_now = estimate.contact_point(i);
            match (estimate.stance[i], schedule.phases[i]) {
                (false, LegPhase::Swing(u)) => {
                    let liftoff = *swing.liftoff.get_or_insert(foot_now);
                    let remaining = (1.0 - u) * swing_duration;
                    let yaw_td = reference.yaw + reference.yaw_rate * remaining;
                    // The desired hip position at touchdown: where the COM is now plus the
                    // desired velocity over the rest of the swing (anchoring it on r_d instead
                    // turns a lag behind the reference into footsteps that pull, measured to
                    // destabilise the trot).
                    let base_td = com.xy() + reference.velocity * remaining;
                    // The footstep rule's "hip" is where the foot stands under the leg: the hip
                    // joint plus the thigh's sideways offset (the foot's position at the stand
                    // pose); the hip joint itself sits 9.5 cm further in and makes a narrow,
                    // roll-unstable trot.
                    let hip_b = self.nominal_feet[i];
                    let hip_td = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_td)
                        * Vector3::new(hip_b.x, hip_b.y, 0.0);
                    let hip_velocity = estimate.state.velocity
                        + estimate.angular_velocity.cross(&(estimate.rotation * hip_b));
                    let step = footstep::plan(
                        &FootstepInput {
                            hip_at_touchdown: Vector3::new(
                                base_td.x + hip_td.x,
                                base_td.y + hip_td.y,
                                body_height,
                            ),
                            hip_velocity: hip_velocity.xy(),
                            base_velocity: com_velocity.xy(),
                            desired_velocity: reference.velocity,
                            stance_fraction: self.scheduler.stance_fraction(),
                            period_s: self.scheduler.period_s(),
                            ground_height: 0.0,
                        },
                        &self.footstep,
                        self.gravity,
                    );
                    swing.target = step.position;
                    reach_limited |= step.reach_limited;
                    let trajectory = SwingTrajectory {
                        start: liftoff,
                        end: step.position,
                        duration_s: swing_duration,
                        apex_m: self.swing_apex_m,
                    };
                    tasks[i] = LegTask::Swing(trajectory.at(u));
                }
                _ => {
                    swing.liftoff = None;
                    swing.target = foot_now;
                }
            }
        }
        self.reach_limited = reach_limited;

        // ConvexMPC every period of the robot's clock.
        if elapsed_s + 1e-9 >= self.next_mpc_s {
            self.next_mpc_s = (self.next_mpc_s + self.mpc_period_s).max(elapsed_s);
            self.post_problem(estimate, reference, com_height);
            mpc.post(&self.mpc_input, elapsed_s);
            self.mpc_solves += 1;
        }
        if let Some(solved) = mpc.take(elapsed_s, &mut self.plan) {
            self.plan_start_s = solved;
        }
        LegPlan {
            tasks,
            mpc_forces: *self.plan.forces_at(elapsed_s - self.plan_start_s),
            com_height_m: com_height,
            taps,
        }
    }

    /// Fills the MPC's problem: the state now, the reference along the horizon, the schedule's
    /// contacts (the first node the controlled stance) and the feet at their targets.
    fn post_problem(
        &mut self,
        estimate: &BaseEstimate,
        reference: &BaseReference,
        com_height: f64,
    ) {
        // The measured yaw, unwrapped to lie within half a turn of the reference.
        let turn = std::f64::consts::TAU;
        let measured = estimate.rpy.z;
        let yaw = measured + turn * ((reference.yaw - measured) / turn).round();
        let input = &mut self.mpc_input;
        input.state = MpcState {
            position: estimate.com,
            rpy: Vector3::new(estimate.rpy.x, estimate.rpy.y, yaw),
            velocity: estimate.com_velocity,
            angular_velocity: estimate.angular_velocity,
        };
        let mpc_dt = self.mpc_dt_s;
        for (k, node) in input.reference.iter_mut().enumerate() {
            let s = (k + 1) as f64 * mpc_dt;
            let xy = reference.position + reference.velocity * s;
            *node = MpcState {
                position: Vector3::new(xy.x, xy.y, com_height),
                rpy: Vector3::new(0.0, 0.0, reference.yaw + reference.yaw_rate * s),
                velocity: Vector3::new(reference.velocity.x, reference.velocity.y, 0.0),
                angular_velocity: Vector3::new(0.0, 0.0, reference.yaw_rate),
            };
        }
        self.scheduler.predict(mpc_dt, &mut input.contact);
        input.contact[0] = estimate.stance;
        input.external_force_z_n = estimate.wrench.base_force.z;
        for feet in input.feet.iter_mut() {
            for i in 0..LEG_COUNT {
                feet[i] = self.swings[i].target;
            }
        }
    }
}
