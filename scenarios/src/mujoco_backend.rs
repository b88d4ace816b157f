//! The MuJoCo backend (optional, `--features mujoco`): MuJoCo 3.17.0 through `mujoco-rs`, on an
//! MJCF world written from tandem's typed robot model and the [`WorldSpec`].
//!
//! It mirrors the rapier backend ([`crate::rapier_backend`]) in behaviour and conventions; what
//! each choice is and why:
//!
//! - **The world's MJCF** ([`crate::mjcf_world`]) is generated, never read from a file: one `<body>`
//!   tree per robot with a `<freejoint>`, names prefixed per robot (`r0/FL_hip`), inertials as
//!   full tensors (`fullinertia`), hinges with the model's range, armature, damping and friction
//!   loss, collision primitives with MuJoCo's half-size conventions (the typed model already uses
//!   them), a floor plane and the static boxes.
//! - **Motors**: one `motor` actuator per hinge (gear 1, `ctrlrange` ± the model's torque limit),
//!   driven through `ctrl`. [`Simulator::set_joint_torques`] clamps first (a non-finite torque
//!   becomes 0) and returns what the motors apply; MuJoCo's joint damping and friction loss are
//!   passive forces and not part of it, as in rapier.
//! - **Contact model**: the scenario states the effective foot-ground μ, and MuJoCo takes the
//!   larger coefficient of a pair (or the higher-priority geom's), so the feet and the floor both
//!   get μ and the model's foot priority and own friction are dropped. The feet use MuJoCo's
//!   *default, stiff* contact (`solimp` 0.9 0.95 0.001, `solref` 0.02 1, no margin) with
//!   `condim` 3 (sliding friction only), not the menagerie's soft, `condim` 6 foot: rapier's
//!   contacts are nearly rigid and have no torsional or rolling friction, and the two backends
//!   must agree on a standing height within 1 cm (measured on a PD stand, kp 60, kd 2: the soft
//!   foot sinks 5 mm more with `condim` 3 and noslip, 14 mm as the menagerie has it). Geom
//!   margins are dropped everywhere (rapier ignores them; a 1 mm margin lifts the stand by
//!   1 mm). Other geoms keep the model's friction and `condim`.
//! - **No slip**: MuJoCo's friction is soft too, so under a constant sideways load a foot
//!   creeps (a PD-standing Go2's feet splay and its trunk sinks 5 mm in 10 s) and a joint's
//!   friction loss lets it creep under a torque below the loss (0.6 mrad in 0.5 s in the
//!   pendulum test). The noslip post-processor ([`crate::mjcf_world::NOSLIP_ITERATIONS`]
//!   iterations) makes dry friction hold, as rapier's does, at roughly twice the cost of a step
//!   without it.
//! - **Integrator**: `implicitfast` at the scenario's dt (1-5 ms): it treats the velocity
//!   derivatives of joint damping (and of any velocity-dependent force) implicitly, so damping
//!   cannot destabilise a step whatever the link inertia, costs about what `Euler` does, and is
//!   what MuJoCo recommends for new models; RK4 would cost four evaluations a step and has no
//!   implicit damping. The controllers' PD law is explicit either way (it is computed outside, at
//!   its own rate). The solver is MuJoCo's default Newton with its own convergence test:
//!   [`WorldSpec::solver_iterations`] (rapier's substeps) does not apply.
//! - **Static boxes** have rapier's default friction (0.5) there, and a foot on one gets the
//!   mean of the two coefficients; here a box gets that mean and contact priority, so a foot on a
//!   box sees the same μ.
//! - **Self-collision** within a robot is off, as in rapier, through the collision bitmasks: the
//!   world's geoms are type 1, robot r's are type 2^(r+1) and collide with the world and every
//!   other robot (at most [`crate::mjcf_world::MAX_ROBOTS`] robots).
//! - **Payloads** are box geoms on the trunk (they collide and the LiDAR's own-trunk exclusion
//!   covers them, as in rapier); their mass and box inertia are folded into the trunk's inertial
//!   (a geom's `mass` does not count once a body has an explicit `<inertial>`).
//! - **Rod**: a body with a `<freejoint>`, a uniform slender rod's inertia and a capsule that
//!   collides with nothing (contype = conaffinity = 0) but rays see; its ends are tied to trunk
//!   mount sites by `equality connect` constraints (site form), whose soft `solref` is tightened
//!   to a time constant of 2·dt (MuJoCo's floor for stability) so the joints do not drift apart.
//!   The mount force ([`Simulator::rod_mount_force`]) is the mount equality's constraint force
//!   (`efc_force`) of the step just taken, turned to act on the trunk.
//! - **State**: q and ν in tandem's convention. MuJoCo's free-joint `qvel` is the body origin's
//!   linear velocity in the world and the angular velocity in the body frame; the backend rotates
//!   the first into B. After each `mj_step` it recomputes the kinematics (`mj_kinematics`) so that
//!   body, site and geom poses (rays, external forces at the COM) are those of the new state;
//!   contacts and their forces are those of the step just taken, as in rapier.
//! - **External forces** ([`Simulator::add_force`]) go to `xfrc_applied` at the body's COM with
//!   the moment of the force about it, for the next step only.
//! - **Divergence**: a non-finite state, or MuJoCo's own bad-state warnings (on which it resets
//!   the data), end the step with [`SimError::Diverged`].

use crate::mjcf_world::{prefix, world_mjcf};
use crate::sim::{BodyRef, FootContacts, RobotState, RodEnd, SimError, Simulator, WorldSpec};
use mujoco_rs::prelude::{MjData, MjModel, MjtConstraint, MjtObjBase, MjtWarning};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use std::cell::RefCell;
use tandem_follower::Vector12;
use tandem_shared::robot::{JOINT_COUNT, JOINT_NAMES, Leg};

/// What a geom is, for contact bookkeeping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum GeomRole {
    Floor,
    Foot { robot: usize, leg: usize },
    Body { robot: usize },
    Other,
}

#[derive(Debug, Clone)]
struct RobotIds {
    trunk: usize,
    qpos: usize,
    dof: usize,
    joint_qpos: [usize; JOINT_COUNT],
    joint_dof: [usize; JOINT_COUNT],
    actuators: [usize; JOINT_COUNT],
    torque_limits: [f64; JOINT_COUNT],
    torques: Vector12,
}

#[derive(Debug, Clone)]
struct RodIds {
    body: usize,
    qpos: usize,
    dof: usize,
    half_length: f64,
    /// The `connect` equality that ties the rod to its mount robot (`rod/joint0`).
    mount_equality: usize,
    /// (body1, anchor in body1, body2, anchor in body2) per spherical joint.
    joints: Vec<(BodyRef, Vector3<f64>, BodyRef, Vector3<f64>)>,
}

/// What [`MujocoSim::lookup`] finds in a compiled world: geom roles, robots, rod.
type Lookup = (Vec<GeomRole>, Vec<RobotIds>, Option<RodIds>);

/// A MuJoCo world of Go2s, boxes and an optional rod.
pub struct MujocoSim {
    // Interior mutability only because mujoco-rs's `mj_ray` wrapper takes `&mut MjData`.
    data: RefCell<MjData<Box<MjModel>>>,
    mjcf: String,
    dt: f64,
    geom_roles: Vec<GeomRole>,
    robots: Vec<RobotIds>,
    rod: Option<RodIds>,
    pending_forces: Vec<(BodyRef, Vector3<f64>, Vector3<f64>)>,
    /// The rod mount's force on the trunk in the last step (see [`Self::mount_force_after_step`]).
    mount_force: Option<Vector3<f64>>,
    bad_state_warnings: i64,
}

impl std::fmt::Debug for MujocoSim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MujocoSim")
            .field("dt", &self.dt)
            .field("robots", &self.robots.len())
            .field("rod", &self.rod.is_some())
            .finish_non_exhaustive()
    }
}

fn build_error(e: impl std::fmt::Display) -> SimError {
    SimError::Build(e.to_string())
}

fn id(model: &MjModel, kind: MjtObjBase, name: &str) -> Result<usize, SimError> {
    model
        .name_to_id(kind, name)
        .ok_or_else(|| SimError::Build(format!("the compiled world has no {kind:?} '{name}'")))
}

impl MujocoSim {
    /// Builds the world.
    pub fn new(spec: &WorldSpec) -> Result<Self, SimError> {
        let mjcf = world_mjcf(spec)?;
        let mut sim = Self::compile(mjcf)?;
        let (roles, robots, rod) = sim.lookup(spec)?;
        let data = sim.data.get_mut();
        // The initial state: the trunk pose is the body's own (written at RobotSpec.initial),
        // the joints come from RobotSpec.initial.
        let qpos = data.qpos_mut();
        for (ids, robot) in robots.iter().zip(&spec.robots) {
            let c = &robot.initial;
            qpos[ids.qpos..ids.qpos + 3].copy_from_slice(c.position.as_slice());
            let q = c.orientation;
            qpos[ids.qpos + 3..ids.qpos + 7].copy_from_slice(&[q.w, q.i, q.j, q.k]);
            for j in 0..JOINT_COUNT {
                qpos[ids.joint_qpos[j]] = c.joints[j];
            }
        }
        data.forward();
        sim.geom_roles = roles;
        sim.robots = robots;
        sim.rod = rod;
        sim.check_state()?;
        Ok(sim)
    }

    /// Ids and addresses of what the world's MJCF named.
    fn lookup(&self, spec: &WorldSpec) -> Result<Lookup, SimError> {
        let data = self.data.borrow();
        let model: &MjModel = data.model();
        let ngeom = model.ngeom() as usize;
        let mut roles = vec![GeomRole::Other; ngeom];
        if let Some(floor) = model.name_to_id(MjtObjBase::mjOBJ_GEOM, "floor") {
            roles[floor] = GeomRole::Floor;
        }
        let geom_body = model.geom_bodyid().to_vec();
        let mut robots = Vec::with_capacity(spec.robots.len());
        for (r, robot) in spec.robots.iter().enumerate() {
            let p = prefix(r);
            let trunk =
                id(model, MjtObjBase::mjOBJ_BODY, &format!("{p}{}", robot.model.bodies[0].name))?;
            let free = id(model, MjtObjBase::mjOBJ_JOINT, &format!("{p}root"))?;
            let mut ids = RobotIds {
                trunk,
                qpos: model.jnt_qposadr()[free] as usize,
                dof: model.jnt_dofadr()[free] as usize,
                joint_qpos: [0; JOINT_COUNT],
                joint_dof: [0; JOINT_COUNT],
                actuators: [0; JOINT_COUNT],
                torque_limits: [0.0; JOINT_COUNT],
                torques: Vector12::zeros(),
            };
            for (j, name) in JOINT_NAMES.iter().enumerate() {
                let joint = id(model, MjtObjBase::mjOBJ_JOINT, &format!("{p}{name}"))?;
                ids.joint_qpos[j] = model.jnt_qposadr()[joint] as usize;
                ids.joint_dof[j] = model.jnt_dofadr()[joint] as usize;
                ids.actuators[j] = id(model, MjtObjBase::mjOBJ_ACTUATOR, &format!("{p}{name}"))?;
                ids.torque_limits[j] = model.actuator_ctrlrange()[ids.actuators[j]][1];
            }
            // Every geom of the robot's bodies; feet by name.
            let robot_bodies: Vec<usize> = robot
                .model
                .bodies
                .iter()
                .map(|b| id(model, MjtObjBase::mjOBJ_BODY, &format!("{p}{}", b.name)))
                .collect::<Result<_, _>>()?;
            for (g, body) in geom_body.iter().enumerate() {
                if robot_bodies.contains(&(*body as usize)) {
                    roles[g] = GeomRole::Body { robot: r };
                }
            }
            for leg in Leg::ALL {
                let foot = model
                    .name_to_id(MjtObjBase::mjOBJ_GEOM, &format!("{p}{}_foot", leg.prefix()))
                    .ok_or_else(|| {
                        SimError::Build(format!("the model has no geom '{}_foot'", leg.prefix()))
                    })?;
                roles[foot] = GeomRole::Foot { robot: r, leg: leg.index() };
            }
            robots.push(ids);
        }
        let rod = match &spec.rod {
            None => None,
            Some(rod) => {
                let body = id(model, MjtObjBase::mjOBJ_BODY, "rod")?;
                let free = id(model, MjtObjBase::mjOBJ_JOINT, "rod/free")?;
                let mount_equality = id(model, MjtObjBase::mjOBJ_EQUALITY, "rod/joint0")?;
                let half = 0.5 * rod.length;
                let mut joints = vec![(
                    BodyRef::Trunk(rod.robot),
                    rod.mount,
                    BodyRef::Rod,
                    Vector3::new(0.0, 0.0, -half),
                )];
                if let RodEnd::Robot { robot, mount } = rod.end {
                    joints.push((
                        BodyRef::Trunk(robot),
                        mount,
                        BodyRef::Rod,
                        Vector3::new(0.0, 0.0, half),
                    ));
                }
                Some(RodIds {
                    body,
                    qpos: model.jnt_qposadr()[free] as usize,
                    dof: model.jnt_dofadr()[free] as usize,
                    half_length: half,
                    mount_equality,
                    joints,
                })
            }
        };
        Ok((roles, robots, rod))
    }

    /// A world from hand-written MJCF, for tests of MuJoCo's joint dynamics (pendulums): it has
    /// no robots and no rod; [`Self::joint_state`], [`Self::set_joint_state`] and
    /// [`Self::set_joint_force`] reach its joints by name.
    pub fn from_xml_for_tests(mjcf: &str) -> Result<Self, SimError> {
        let mut sim = Self::compile(mjcf.to_string())?;
        let data = sim.data.get_mut();
        let ngeom = data.model().ngeom() as usize;
        let mut roles = vec![GeomRole::Other; ngeom];
        if let Some(floor) = data.model().name_to_id(MjtObjBase::mjOBJ_GEOM, "floor") {
            roles[floor] = GeomRole::Floor;
        }
        data.forward();
        sim.geom_roles = roles;
        Ok(sim)
    }

    fn compile(mjcf: String) -> Result<Self, SimError> {
        let model = MjModel::from_xml_string(&mjcf).map_err(build_error)?;
        let dt = model.opt().timestep;
        let data = MjData::new(Box::new(model));
        Ok(Self {
            data: RefCell::new(data),
            mjcf,
            dt,
            geom_roles: Vec::new(),
            robots: Vec::new(),
            rod: None,
            pending_forces: Vec::new(),
            mount_force: None,
            bad_state_warnings: 0,
        })
    }

    /// The MJCF text the world was compiled from.
    pub fn mjcf(&self) -> &str {
        &self.mjcf
    }

    /// Total mass of the compiled world's bodies [kg] (a check on the generated inertials).
    pub fn total_mass(&self) -> f64 {
        self.data.borrow().model().body_mass().iter().sum()
    }

    /// Armature, damping and friction loss of a robot's joints as MuJoCo compiled them, in
    /// tandem's joint order.
    pub fn joint_dynamics(&self, robot: usize) -> [(f64, f64, f64); JOINT_COUNT] {
        let data = self.data.borrow();
        let model = data.model();
        let ids = &self.robots[robot];
        std::array::from_fn(|j| {
            let d = ids.joint_dof[j];
            (model.dof_armature()[d], model.dof_damping()[d], model.dof_frictionloss()[d])
        })
    }

    /// `qpos` and `qvel` addresses of a joint; panics on an unknown name (test helpers).
    fn joint_address(&self, name: &str) -> (usize, usize) {
        let data = self.data.borrow();
        let model = data.model();
        let joint = model
            .name_to_id(MjtObjBase::mjOBJ_JOINT, name)
            .unwrap_or_else(|| panic!("no joint '{name}'"));
        (model.jnt_qposadr()[joint] as usize, model.jnt_dofadr()[joint] as usize)
    }

    /// Angle and rate of a hinge (tests).
    pub fn joint_state(&self, name: &str) -> (f64, f64) {
        let (q, v) = self.joint_address(name);
        let data = self.data.borrow();
        (data.qpos()[q], data.qvel()[v])
    }

    /// Sets the angle and rate of a hinge (tests).
    pub fn set_joint_state(&mut self, name: &str, angle: f64, rate: f64) {
        let (q, v) = self.joint_address(name);
        let data = self.data.get_mut();
        data.qpos_mut()[q] = angle;
        data.qvel_mut()[v] = rate;
        data.forward();
    }

    /// Sets a generalized force on a hinge (`qfrc_applied`) for all following steps (tests).
    pub fn set_joint_force(&mut self, name: &str, torque: f64) {
        let (_, v) = self.joint_address(name);
        self.data.get_mut().qfrc_applied_mut()[v] = torque;
    }

    fn free_pose(qpos: &[f64], a: usize) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(qpos[a], qpos[a + 1], qpos[a + 2]),
            UnitQuaternion::from_quaternion(Quaternion::new(
                qpos[a + 3],
                qpos[a + 4],
                qpos[a + 5],
                qpos[a + 6],
            )),
        )
    }

    fn body_id(&self, body: BodyRef) -> usize {
        match body {
            BodyRef::Trunk(r) => self.robots[r].trunk,
            BodyRef::Rod => self.rod.as_ref().expect("the world has a rod").body,
        }
    }

    fn free_address(&self, body: BodyRef) -> (usize, usize) {
        match body {
            BodyRef::Trunk(r) => (self.robots[r].qpos, self.robots[r].dof),
            BodyRef::Rod => {
                let rod = self.rod.as_ref().expect("the world has a rod");
                (rod.qpos, rod.dof)
            }
        }
    }

    /// The force the rod's mount `connect` equality (id `equality`) exerted on the trunk in the
    /// step just taken: `None` when the solver had no rows for it. A `connect` has three rows
    /// whose residual is site1 − site2 in world coordinates (site1 on the rod, site2 the trunk's
    /// mount site), so its Jacobian is J(site1) − J(site2): the rows' `efc_force` acts on the
    /// rod with its sign and on the trunk with the opposite one, along the world axes. Sign and
    /// frame are checked on a level rod between two PD-standing robots (each mount carries half
    /// its weight downwards, and a pull on the far robot reaches the mount along the pull:
    /// tests/mujoco_backend.rs).
    ///
    /// Call it only right after `mj_step`, which ran the constraint solver for the current rows.
    // mujoco-rs marks `efc_force` unsafe to read because MuJoCo leaves it uninitialised until
    // the solver runs; here it just has.
    #[allow(unsafe_code)]
    fn mount_force_after_step(
        data: &MjData<Box<MjModel>>,
        equality: usize,
    ) -> Option<Vector3<f64>> {
        // SAFETY: the caller has just run `mj_step`, whose constraint solver wrote `efc_force`
        // for all `nefc` rows; nothing has reallocated the constraint arrays since.
        let forces = unsafe { data.efc_force() };
        let mut force = Vector3::zeros();
        let mut rows = 0;
        for ((kind, id), f) in data.efc_type().iter().zip(data.efc_id()).zip(forces) {
            if *kind == MjtConstraint::mjCNSTR_EQUALITY && *id as usize == equality {
                if rows < 3 {
                    force[rows] = -f;
                }
                rows += 1;
            }
        }
        (rows == 3).then_some(force)
    }

    /// Whether MuJoCo flagged a bad state (it resets the data when it does).
    fn bad_state_count(data: &MjData<Box<MjModel>>) -> i64 {
        let w = data.warning();
        [MjtWarning::mjWARN_BADQPOS, MjtWarning::mjWARN_BADQVEL, MjtWarning::mjWARN_BADQACC]
            .iter()
            .map(|k| i64::from(w[*k as usize].number))
            .sum()
    }

    fn check_state(&mut self) -> Result<(), SimError> {
        let data = self.data.get_mut();
        let time = data.time();
        let bad = Self::bad_state_count(data);
        if bad > self.bad_state_warnings {
            self.bad_state_warnings = bad;
            return Err(SimError::Diverged {
                time,
                what: "MuJoCo found a bad position, velocity or acceleration".into(),
            });
        }
        if data.qpos().iter().chain(data.qvel()).any(|v| !v.is_finite()) {
            return Err(SimError::Diverged { time, what: "the world's state".into() });
        }
        Ok(())
    }
}

impl Simulator for MujocoSim {
    fn backend(&self) -> &'static str {
        "mujoco"
    }

    fn version(&self) -> String {
        format!("mujoco {}", mujoco_rs::mujoco_version())
    }

    fn dt(&self) -> f64 {
        self.dt
    }

    fn time(&self) -> f64 {
        self.data.borrow().time()
    }

    fn robot_count(&self) -> usize {
        self.robots.len()
    }

    fn robot_state(&self, robot: usize) -> RobotState {
        let ids = &self.robots[robot];
        let data = self.data.borrow();
        let (qpos, qvel) = (data.qpos(), data.qvel());
        let pose = Self::free_pose(qpos, ids.qpos);
        let d = ids.dof;
        // MuJoCo's free joint: origin velocity in the world, angular velocity in the body.
        let origin_velocity = Vector3::new(qvel[d], qvel[d + 1], qvel[d + 2]);
        let omega_body = Vector3::new(qvel[d + 3], qvel[d + 4], qvel[d + 5]);
        let mut joints = Vector12::zeros();
        let mut rates = Vector12::zeros();
        for j in 0..JOINT_COUNT {
            joints[j] = qpos[ids.joint_qpos[j]];
            rates[j] = qvel[ids.joint_dof[j]];
        }
        RobotState::from_trunk(&pose, &origin_velocity, &omega_body, joints, &rates)
    }

    fn foot_contacts(&self, robot: usize) -> FootContacts {
        let mut out = FootContacts::default();
        let data = self.data.borrow();
        for (i, c) in data.contact().iter().enumerate() {
            if c.exclude != 0 || c.geom1 < 0 || c.geom2 < 0 {
                continue;
            }
            let (g1, g2) = (c.geom1 as usize, c.geom2 as usize);
            let (foot_is_geom2, leg) = match (self.geom_roles[g1], self.geom_roles[g2]) {
                (GeomRole::Floor, GeomRole::Foot { robot: r, leg }) if r == robot => (true, leg),
                (GeomRole::Foot { robot: r, leg }, GeomRole::Floor) if r == robot => (false, leg),
                _ => continue,
            };
            // The normal (the frame's first row) points from geom1 to geom2, and the contact
            // force pushes geom2 along it.
            let f = data.contact_force(i);
            let normal = Vector3::new(c.frame[0], c.frame[1], c.frame[2]);
            let sign = if foot_is_geom2 { 1.0 } else { -1.0 };
            out.in_contact[leg] = true;
            out.force[leg] += normal * (sign * f[0]);
        }
        out
    }

    fn non_foot_ground_contact(&self, robot: usize) -> bool {
        let data = self.data.borrow();
        data.contact().iter().any(|c| {
            if c.exclude != 0 || c.geom1 < 0 || c.geom2 < 0 {
                return false;
            }
            matches!(
                (self.geom_roles[c.geom1 as usize], self.geom_roles[c.geom2 as usize]),
                (GeomRole::Floor, GeomRole::Body { robot: r }) | (GeomRole::Body { robot: r }, GeomRole::Floor)
                    if r == robot
            )
        })
    }

    fn set_joint_torques(&mut self, robot: usize, torques: &Vector12) -> Vector12 {
        let ids = &mut self.robots[robot];
        for j in 0..JOINT_COUNT {
            let tau = if torques[j].is_finite() { torques[j] } else { 0.0 };
            let limit = ids.torque_limits[j];
            ids.torques[j] = tau.clamp(-limit, limit);
        }
        ids.torques
    }

    fn add_force(&mut self, body: BodyRef, force: Vector3<f64>, point: Vector3<f64>) {
        self.pending_forces.push((body, force, point));
    }

    fn body_pose(&self, body: BodyRef) -> Isometry3<f64> {
        let (q, _) = self.free_address(body);
        Self::free_pose(self.data.borrow().qpos(), q)
    }

    fn point_velocity(&self, body: BodyRef, point: Vector3<f64>) -> Vector3<f64> {
        let (q, d) = self.free_address(body);
        let data = self.data.borrow();
        let pose = Self::free_pose(data.qpos(), q);
        let qvel = data.qvel();
        let v = Vector3::new(qvel[d], qvel[d + 1], qvel[d + 2]);
        let w = pose.rotation * Vector3::new(qvel[d + 3], qvel[d + 4], qvel[d + 5]);
        v + w.cross(&(point - pose.translation.vector))
    }

    fn cast_rays(
        &self,
        origin: Vector3<f64>,
        directions: &[Vector3<f64>],
        max_range: f64,
        hits: &mut Vec<f64>,
    ) {
        // As in rapier: rays ignore the trunk nearest to the origin (the sensor's own housing).
        let own_trunk = (0..self.robots.len())
            .min_by(|a, b| {
                let da = (self.body_pose(BodyRef::Trunk(*a)).translation.vector - origin).norm();
                let db = (self.body_pose(BodyRef::Trunk(*b)).translation.vector - origin).norm();
                da.total_cmp(&db)
            })
            .map(|r| self.robots[r].trunk);
        let mut data = self.data.borrow_mut();
        hits.clear();
        let o = [origin.x, origin.y, origin.z];
        for d in directions {
            let (geom, distance) = data.ray(&o, &[d.x, d.y, d.z], None, true, own_trunk, None);
            hits.push(match geom {
                Some(_) if distance >= 0.0 && distance <= max_range => distance,
                _ => f64::INFINITY,
            });
        }
    }

    fn rod_joint_gaps(&self) -> Vec<f64> {
        let Some(rod) = &self.rod else { return Vec::new() };
        rod.joints
            .iter()
            .map(|(b1, a1, b2, a2)| {
                let p1 = self.body_pose(*b1) * Point3::from(*a1);
                let p2 = self.body_pose(*b2) * Point3::from(*a2);
                (p1 - p2).norm()
            })
            .collect()
    }

    fn rod_ends(&self) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let rod = self.rod.as_ref()?;
        let pose = self.body_pose(BodyRef::Rod);
        let h = rod.half_length;
        Some(((pose * Point3::new(0.0, 0.0, -h)).coords, (pose * Point3::new(0.0, 0.0, h)).coords))
    }

    fn rod_mount_force(&self) -> Option<Vector3<f64>> {
        self.mount_force
    }

    fn step(&mut self) -> Result<(), SimError> {
        let pending = std::mem::take(&mut self.pending_forces);
        let targets: Vec<(usize, Vector3<f64>, Vector3<f64>)> =
            pending.iter().map(|(b, f, p)| (self.body_id(*b), *f, *p)).collect();
        let data = self.data.get_mut();
        for ids in &self.robots {
            for j in 0..JOINT_COUNT {
                data.ctrl_mut()[ids.actuators[j]] = ids.torques[j];
            }
        }
        let coms: Vec<Vector3<f64>> = targets
            .iter()
            .map(|(b, _, _)| {
                let c = data.xipos()[*b];
                Vector3::new(c[0], c[1], c[2])
            })
            .collect();
        let xfrc = data.xfrc_applied_mut();
        for w in xfrc.iter_mut() {
            *w = [0.0; 6];
        }
        for ((b, force, point), com) in targets.iter().zip(coms) {
            let moment = (point - com).cross(force);
            let w = &mut xfrc[*b];
            for k in 0..3 {
                w[k] += force[k];
                w[k + 3] += moment[k];
            }
        }
        data.step();
        self.mount_force = self
            .rod
            .as_ref()
            .and_then(|rod| Self::mount_force_after_step(data, rod.mount_equality));
        // mj_step leaves poses at the state it started from: bring them to the new one.
        data.kinematics();
        self.check_state()
    }
}
