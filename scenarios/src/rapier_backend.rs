//! The rapier backend (default; pure Rust): rapier3d multibody articulations built from tandem's
//! typed robot model.
//!
//! Each robot is one multibody: a free root (the trunk) and one revolute joint per hinge, with the
//! model's joint limits, armature, viscous damping and friction loss on the multibody's degrees of
//! freedom. Rapier has no torque-mode motor: a joint torque τ is applied as the pair +τ·a on the
//! child link and −τ·a on its parent (a the joint axis in the world), which for a multibody is
//! exactly the generalized force. Joint angles and rates are read from the multibody's
//! generalized coordinates, never from the link bodies' velocities (they lag the solver).

use crate::geometry::{
    from_glam, geom_shape, matrix_to_glam, pose_from_glam, pose_to_glam, to_glam,
};
use crate::sim::{
    BodyRef, BoxSpec, FootContacts, RobotSpec, RobotState, RodEnd, RodSpec, SimError, Simulator,
    WorldSpec, yaw_rotation,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::math::Vector;
use rapier3d_f64::prelude::*;
use tandem_follower::Vector12;
use tandem_follower::model::{BodyJoint, RobotModel};
use tandem_shared::robot::{JOINT_COUNT, JOINT_NAMES, LEG_COUNT, Leg};

/// The rapier crate's version, for run summaries.
pub const RAPIER_VERSION: &str = "rapier3d-f64 0.36.1";

/// One hinge of a robot, in tandem's joint order.
#[derive(Debug, Clone, Copy)]
struct Hinge {
    parent: RigidBodyHandle,
    child: RigidBodyHandle,
    /// Axis in the child frame.
    axis: Vector3<f64>,
    /// Index of the joint's degree of freedom in the multibody.
    dof: usize,
    torque_limit: f64,
}

#[derive(Debug)]
struct RobotHandles {
    trunk: RigidBodyHandle,
    links: Vec<RigidBodyHandle>,
    hinges: [Hinge; JOINT_COUNT],
    feet: [ColliderHandle; LEG_COUNT],
    other_colliders: Vec<ColliderHandle>,
    torques: Vector12,
}

#[derive(Debug)]
struct RodHandles {
    body: RigidBodyHandle,
    /// (body1, anchor in body1, body2, anchor in body2) per spherical joint.
    joints: Vec<(RigidBodyHandle, Vector3<f64>, RigidBodyHandle, Vector3<f64>)>,
    /// The mount joint's handle (the first of `joints`).
    mount_joint: ImpulseJointHandle,
    half_length: f64,
}

/// A rapier world of Go2s, boxes and an optional rod.
pub struct RapierSim {
    pipeline: PhysicsPipeline,
    params: IntegrationParameters,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
    gravity: Vector,
    ground: ColliderHandle,
    robots: Vec<RobotHandles>,
    rod: Option<RodHandles>,
    pending_forces: Vec<(BodyRef, Vector3<f64>, Vector3<f64>)>,
    steps: u64,
}

/// Colliders that only LiDAR rays see (the rod): member of a group nothing collides with.
fn ray_only_groups() -> InteractionGroups {
    InteractionGroups::new(Group::GROUP_32, Group::NONE, InteractionTestMode::And)
}

impl RapierSim {
    /// Builds the world.
    pub fn new(spec: &WorldSpec) -> Result<Self, SimError> {
        if !(spec.dt > 0.0 && spec.dt <= 0.01) {
            return Err(SimError::Build(format!("time step {} s is outside (0, 0.01]", spec.dt)));
        }
        let mut params = IntegrationParameters { dt: spec.dt, ..IntegrationParameters::default() };
        params.num_solver_iterations = spec.solver_iterations.max(1);
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let ground_body = bodies.insert(RigidBodyBuilder::fixed().build());
        let ground = colliders.insert_with_parent(
            ColliderBuilder::cuboid(500.0, 500.0, 0.5)
                .translation(Vector::new(0.0, 0.0, -0.5))
                .friction(spec.friction)
                .friction_combine_rule(CoefficientCombineRule::Average)
                .build(),
            ground_body,
            &mut bodies,
        );
        for b in &spec.boxes {
            add_static_box(&mut bodies, &mut colliders, b);
        }
        let mut sim = Self {
            pipeline: PhysicsPipeline::new(),
            params,
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            bodies,
            colliders,
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            gravity: Vector::new(0.0, 0.0, -spec.gravity),
            ground,
            robots: Vec::new(),
            rod: None,
            pending_forces: Vec::new(),
            steps: 0,
        };
        for robot in &spec.robots {
            let handles = sim.add_robot(robot, spec.friction)?;
            sim.robots.push(handles);
        }
        if let Some(rod) = &spec.rod {
            sim.rod = Some(sim.add_rod(rod)?);
        }
        Ok(sim)
    }

    fn add_robot(&mut self, spec: &RobotSpec, friction: f64) -> Result<RobotHandles, SimError> {
        let model: &RobotModel = &spec.model;
        let root_pose = Isometry3::from_parts(
            Translation3::from(spec.initial.position),
            spec.initial.orientation,
        );
        // Bodies at zero joint angles: the multibody starts with all coordinates at zero.
        let mut world_poses: Vec<Isometry3<f64>> = Vec::with_capacity(model.bodies.len());
        let mut links = Vec::with_capacity(model.bodies.len());
        let mut feet: [Option<ColliderHandle>; LEG_COUNT] = [None; LEG_COUNT];
        let mut other_colliders = Vec::new();
        for body in &model.bodies {
            let pose = match body.parent {
                None => root_pose,
                Some(p) => {
                    if body.orientation != UnitQuaternion::identity() {
                        return Err(SimError::Build(format!(
                            "body '{}': rotated hinge bodies are not supported by the rapier backend",
                            body.name
                        )));
                    }
                    world_poses[p] * Translation3::from(body.position)
                }
            };
            world_poses.push(pose);
            let inertial = &body.inertial;
            let handle = self.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(pose_to_glam(&pose))
                    .additional_mass_properties(MassProperties::with_inertia_matrix(
                        to_glam(&inertial.com),
                        inertial.mass,
                        matrix_to_glam(&inertial.inertia),
                    ))
                    .can_sleep(false)
                    .build(),
            );
            for geom in &body.geoms {
                let is_foot = Leg::ALL.iter().find(|l| geom.name == format!("{}_foot", l.prefix()));
                let (shape, local) = geom_shape(geom);
                let mu = if is_foot.is_some() { friction } else { geom.contact.friction[0] };
                let collider = self.colliders.insert_with_parent(
                    ColliderBuilder::new(shape)
                        .position(pose_to_glam(&local))
                        .density(0.0)
                        .friction(mu)
                        .friction_combine_rule(CoefficientCombineRule::Average)
                        .build(),
                    handle,
                    &mut self.bodies,
                );
                match is_foot {
                    Some(leg) => feet[leg.index()] = Some(collider),
                    None => other_colliders.push(collider),
                }
            }
            links.push(handle);
        }
        let trunk = links[0];
        for payload in &spec.payloads {
            let h = payload.half_extents;
            let collider = self.colliders.insert_with_parent(
                ColliderBuilder::cuboid(h.x, h.y, h.z)
                    .translation(to_glam(&payload.position))
                    .mass(payload.mass)
                    .build(),
                trunk,
                &mut self.bodies,
            );
            other_colliders.push(collider);
        }
        let mut hinge_joints = Vec::new();
        for (i, body) in model.bodies.iter().enumerate() {
            let (Some(parent), BodyJoint::Hinge(joint)) = (body.parent, &body.joint) else {
                continue;
            };
            let builder = RevoluteJointBuilder::new(to_glam(&joint.axis.into_inner()))
                .local_anchor1(to_glam(&body.position))
                .local_anchor2(Vector::ZERO)
                .limits([joint.range.0, joint.range.1]);
            self.multibody_joints.insert(links[parent], links[i], builder, true).ok_or_else(
                || SimError::Build(format!("joint '{}' cannot join the multibody", joint.name)),
            )?;
            hinge_joints.push((i, parent, joint.clone()));
        }
        let multibody = self.multibody_mut(trunk);
        multibody.set_self_contacts_enabled(false);
        // Rapier adds 0.1 damping on every angular DoF, the free root included: start from none.
        multibody.damping_mut().fill(0.0);
        let mut hinges = Vec::with_capacity(JOINT_COUNT);
        let mut displacement = vec![0.0; multibody.ndofs()];
        for name in JOINT_NAMES {
            let (i, parent, joint) = hinge_joints
                .iter()
                .find(|(_, _, j)| j.name == name)
                .ok_or_else(|| SimError::Build(format!("the model has no joint '{name}'")))?;
            let link_id =
                self.multibody_joints.rigid_body_link(links[*i]).map(|l| l.id).ok_or_else(
                    || SimError::Build(format!("joint '{name}' is not in the multibody")),
                )?;
            let multibody = self.multibody_mut(trunk);
            let dof = multibody.link(link_id).expect("link exists").assembly_id();
            set_joint_dynamics(multibody, dof, joint.armature, joint.damping, joint.friction_loss);
            displacement[dof] = spec.initial.joints[hinges.len()];
            hinges.push(Hinge {
                parent: links[*parent],
                child: links[*i],
                axis: joint.axis.into_inner(),
                dof,
                torque_limit: joint.torque_limit,
            });
        }
        let multibody = self.multibody_mut(trunk);
        multibody.apply_displacements(&displacement);
        let (bodies, multibody) = self.bodies_and_multibody(trunk);
        multibody.forward_kinematics(bodies, true);
        multibody.update_rigid_bodies(bodies, true);
        let mut foot_handles = [ColliderHandle::invalid(); LEG_COUNT];
        for leg in Leg::ALL {
            foot_handles[leg.index()] = feet[leg.index()].ok_or_else(|| {
                SimError::Build(format!("the model has no geom '{}_foot'", leg.prefix()))
            })?;
        }
        Ok(RobotHandles {
            trunk,
            links,
            hinges: hinges.try_into().expect("12 hinges"),
            feet: foot_handles,
            other_colliders,
            torques: Vector12::zeros(),
        })
    }

    fn add_rod(&mut self, spec: &RodSpec) -> Result<RodHandles, SimError> {
        let robot = self
            .robots
            .get(spec.robot)
            .ok_or_else(|| SimError::Build("the rod's robot does not exist".into()))?;
        let trunk = robot.trunk;
        let trunk_pose = pose_from_glam(self.bodies[trunk].position());
        let start = trunk_pose * nalgebra::Point3::from(spec.mount);
        let direction = spec
            .direction
            .try_normalize(1e-9)
            .ok_or_else(|| SimError::Build("the rod direction is zero".into()))?;
        let centre = start.coords + direction * (0.5 * spec.length);
        let rotation =
            UnitQuaternion::rotation_between(&Vector3::z(), &direction).unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            });
        let half = 0.5 * spec.length;
        // A uniform slender rod along its local z.
        let transverse = spec.mass * spec.length * spec.length / 12.0;
        let body = self.bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(pose_to_glam(&Isometry3::from_parts(Translation3::from(centre), rotation)))
                .additional_mass_properties(MassProperties::new(
                    Vector::ZERO,
                    spec.mass,
                    Vector::new(
                        transverse,
                        transverse,
                        0.5 * spec.mass * spec.radius * spec.radius,
                    ),
                ))
                .can_sleep(false)
                .build(),
        );
        self.colliders.insert_with_parent(
            ColliderBuilder::capsule_z(half, spec.radius)
                .density(0.0)
                .collision_groups(ray_only_groups())
                .build(),
            body,
            &mut self.bodies,
        );
        let mut joints = vec![(trunk, spec.mount, body, Vector3::new(0.0, 0.0, -half))];
        if let RodEnd::Robot { robot, mount } = spec.end {
            let other = self
                .robots
                .get(robot)
                .ok_or_else(|| SimError::Build("the rod's far robot does not exist".into()))?
                .trunk;
            joints.push((other, mount, body, Vector3::new(0.0, 0.0, half)));
        }
        let handles: Vec<ImpulseJointHandle> = joints
            .iter()
            .map(|(b1, a1, b2, a2)| {
                let joint = SphericalJointBuilder::new()
                    .local_anchor1(to_glam(a1))
                    .local_anchor2(to_glam(a2));
                self.impulse_joints.insert(*b1, *b2, joint, true)
            })
            .collect();
        Ok(RodHandles { body, joints, mount_joint: handles[0], half_length: half })
    }

    fn multibody_mut(&mut self, trunk: RigidBodyHandle) -> &mut Multibody {
        let link = *self
            .multibody_joints
            .rigid_body_link(trunk)
            .expect("robot trunks are multibody roots");
        self.multibody_joints.get_multibody_mut(link.multibody).expect("multibody exists")
    }

    fn multibody(&self, trunk: RigidBodyHandle) -> &Multibody {
        let link =
            self.multibody_joints.rigid_body_link(trunk).expect("robot trunks are multibody roots");
        self.multibody_joints.get_multibody(link.multibody).expect("multibody exists")
    }

    fn bodies_and_multibody(
        &mut self,
        trunk: RigidBodyHandle,
    ) -> (&mut RigidBodySet, &mut Multibody) {
        let link = *self
            .multibody_joints
            .rigid_body_link(trunk)
            .expect("robot trunks are multibody roots");
        let mb = self.multibody_joints.get_multibody_mut(link.multibody).expect("multibody exists");
        (&mut self.bodies, mb)
    }

    fn body_handle(&self, body: BodyRef) -> RigidBodyHandle {
        match body {
            BodyRef::Trunk(r) => self.robots[r].trunk,
            BodyRef::Rod => self.rod.as_ref().expect("the world has a rod").body,
        }
    }

    fn apply_forces(&mut self) {
        for robot in &self.robots {
            for link in &robot.links {
                let rb = &mut self.bodies[*link];
                rb.reset_forces(false);
                rb.reset_torques(false);
            }
            for (hinge, tau) in robot.hinges.iter().zip(robot.torques.iter()) {
                let axis = self.bodies[hinge.child].rotation() * to_glam(&hinge.axis);
                self.bodies[hinge.child].add_torque(axis * *tau, false);
                self.bodies[hinge.parent].add_torque(axis * -*tau, false);
            }
        }
        if let Some(rod) = &self.rod {
            let rb = &mut self.bodies[rod.body];
            rb.reset_forces(false);
            rb.reset_torques(false);
        }
        for (body, force, point) in std::mem::take(&mut self.pending_forces) {
            let handle = self.body_handle(body);
            self.bodies[handle].add_force_at_point(to_glam(&force), to_glam(&point), false);
        }
    }
}

/// MuJoCo's joint dynamics on one multibody degree of freedom: armature (reflected rotor
/// inertia on M's diagonal), viscous damping and dry friction (friction loss).
fn set_joint_dynamics(
    multibody: &mut Multibody,
    dof: usize,
    armature: f64,
    damping: f64,
    friction_loss: f64,
) {
    multibody.armature_mut()[dof] = armature;
    multibody.damping_mut()[dof] = damping;
    multibody.frictions_mut()[dof] = friction_loss;
}

fn add_static_box(bodies: &mut RigidBodySet, colliders: &mut ColliderSet, b: &BoxSpec) {
    let pose = Isometry3::from_parts(Translation3::from(b.position), yaw_rotation(b.yaw));
    let handle = bodies.insert(RigidBodyBuilder::fixed().pose(pose_to_glam(&pose)).build());
    colliders.insert_with_parent(
        ColliderBuilder::cuboid(b.half_extents.x, b.half_extents.y, b.half_extents.z).build(),
        handle,
        bodies,
    );
}

impl Simulator for RapierSim {
    fn backend(&self) -> &'static str {
        "rapier"
    }

    fn version(&self) -> String {
        RAPIER_VERSION.to_string()
    }

    fn dt(&self) -> f64 {
        self.params.dt
    }

    fn time(&self) -> f64 {
        self.steps as f64 * self.params.dt
    }

    fn robot_count(&self) -> usize {
        self.robots.len()
    }

    fn robot_state(&self, robot: usize) -> RobotState {
        let handles = &self.robots[robot];
        let multibody = self.multibody(handles.trunk);
        let root = multibody.root();
        let pose = pose_from_glam(root.local_to_world());
        let mut joints = Vector12::zeros();
        let mut rates = Vector12::zeros();
        let velocities = multibody.generalized_velocity();
        for (j, hinge) in handles.hinges.iter().enumerate() {
            let link_id =
                self.multibody_joints.rigid_body_link(hinge.child).expect("hinge link").id;
            joints[j] = multibody.link(link_id).expect("link").joint().coords()[3];
            rates[j] = velocities[hinge.dof];
        }
        // The free root's generalized velocity is the trunk origin's linear velocity and the
        // trunk's angular velocity, both in the world (checked against finite differences of the
        // pose in the tests); tandem wants them in B.
        let origin_velocity = Vector3::new(velocities[0], velocities[1], velocities[2]);
        let omega = Vector3::new(velocities[3], velocities[4], velocities[5]);
        RobotState::from_trunk(
            &pose,
            &origin_velocity,
            &(pose.rotation.inverse() * omega),
            joints,
            &rates,
        )
    }

    fn foot_contacts(&self, robot: usize) -> FootContacts {
        let mut out = FootContacts::default();
        for (i, foot) in self.robots[robot].feet.iter().enumerate() {
            if let Some(pair) = self.narrow_phase.contact_pair(*foot, self.ground) {
                out.in_contact[i] = pair.has_any_active_contact();
                let impulse = from_glam(pair.total_impulse());
                // The pair's impulse is the one on collider2; the robot's foot may be either.
                let sign = if pair.collider1 == *foot { -1.0 } else { 1.0 };
                out.force[i] = impulse * (sign / self.params.dt);
            }
        }
        out
    }

    fn non_foot_ground_contact(&self, robot: usize) -> bool {
        self.robots[robot].other_colliders.iter().any(|c| {
            self.narrow_phase
                .contact_pair(*c, self.ground)
                .is_some_and(|p| p.has_any_active_contact())
        })
    }

    fn set_joint_torques(&mut self, robot: usize, torques: &Vector12) -> Vector12 {
        let handles = &mut self.robots[robot];
        for (j, hinge) in handles.hinges.iter().enumerate() {
            let tau = if torques[j].is_finite() { torques[j] } else { 0.0 };
            handles.torques[j] = tau.clamp(-hinge.torque_limit, hinge.torque_limit);
        }
        handles.torques
    }

    fn add_force(&mut self, body: BodyRef, force: Vector3<f64>, point: Vector3<f64>) {
        self.pending_forces.push((body, force, point));
    }

    fn body_pose(&self, body: BodyRef) -> Isometry3<f64> {
        match body {
            BodyRef::Trunk(r) => {
                pose_from_glam(self.multibody(self.robots[r].trunk).root().local_to_world())
            }
            BodyRef::Rod => pose_from_glam(self.bodies[self.body_handle(body)].position()),
        }
    }

    fn point_velocity(&self, body: BodyRef, point: Vector3<f64>) -> Vector3<f64> {
        match body {
            BodyRef::Trunk(r) => {
                let state = self.robot_state(r);
                state.world_linear_velocity()
                    + state.world_angular_velocity().cross(&(point - state.config.position))
            }
            BodyRef::Rod => {
                let rb = &self.bodies[self.body_handle(body)];
                from_glam(rb.velocity_at_point(to_glam(&point)))
            }
        }
    }

    fn cast_rays(
        &self,
        origin: Vector3<f64>,
        directions: &[Vector3<f64>],
        max_range: f64,
        hits: &mut Vec<f64>,
    ) {
        // The sensor does not see its own housing: rays ignore the colliders of the trunk that
        // the ray origin sits in (the LiDAR is inside the Go2's head sphere).
        let own_trunk = self.robots.iter().map(|r| r.trunk).min_by(|a, b| {
            let da = (from_glam(self.bodies[*a].translation()) - origin).norm();
            let db = (from_glam(self.bodies[*b].translation()) - origin).norm();
            da.total_cmp(&db)
        });
        let mut filter = QueryFilter::default();
        if let Some(trunk) = own_trunk {
            filter = filter.exclude_rigid_body(trunk);
        }
        let query = self.broad_phase.as_query_pipeline(
            self.narrow_phase.query_dispatcher(),
            &self.bodies,
            &self.colliders,
            filter,
        );
        hits.clear();
        let o = to_glam(&origin);
        for d in directions {
            let ray = Ray::new(o, to_glam(d));
            hits.push(query.cast_ray(&ray, max_range, true).map_or(f64::INFINITY, |(_, toi)| toi));
        }
    }

    fn rod_joint_gaps(&self) -> Vec<f64> {
        let Some(rod) = &self.rod else { return Vec::new() };
        rod.joints
            .iter()
            .map(|(b1, a1, b2, a2)| {
                let p1 = pose_from_glam(self.bodies[*b1].position()) * nalgebra::Point3::from(*a1);
                let p2 = pose_from_glam(self.bodies[*b2].position()) * nalgebra::Point3::from(*a2);
                (p1 - p2).norm()
            })
            .collect()
    }

    fn rod_ends(&self) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let rod = self.rod.as_ref()?;
        let pose = pose_from_glam(self.bodies[rod.body].position());
        let h = rod.half_length;
        Some((
            (pose * nalgebra::Point3::new(0.0, 0.0, -h)).coords,
            (pose * nalgebra::Point3::new(0.0, 0.0, h)).coords,
        ))
    }

    fn rod_mount_force(&self) -> Option<Vector3<f64>> {
        // The solver's impulse of the last substep along the joint frame's axes, which for a
        // spherical joint with anchors only are the first body's (the trunk's) axes, acting on
        // that body with this sign; each of the `num_solver_iterations` substeps lasts
        // dt / substeps (both checked on a rod hanging between two robots, each carrying half
        // its weight: tests/rapier_backend.rs).
        let rod = self.rod.as_ref()?;
        let joint = self.impulse_joints.get(rod.mount_joint)?;
        let impulse = Vector3::new(joint.impulses[0], joint.impulses[1], joint.impulses[2]);
        let trunk = pose_from_glam(self.bodies[rod.joints[0].0].position());
        let substep = self.params.dt / self.params.num_solver_iterations as f64;
        Some(trunk.rotation * impulse / substep)
    }

    fn step(&mut self) -> Result<(), SimError> {
        self.apply_forces();
        self.pipeline.step(
            self.gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
        self.steps += 1;
        for (i, robot) in self.robots.iter().enumerate() {
            let state = self.multibody(robot.trunk).generalized_velocity();
            let pose = self.multibody(robot.trunk).root().local_to_world();
            if !pose.is_finite() || state.iter().any(|v| !v.is_finite()) {
                return Err(SimError::Diverged {
                    time: self.time(),
                    what: format!("robot {i}'s state"),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod pendulum {
    //! Rapier's armature, damping and friction loss on a single pendulum, against the closed forms
    //! MuJoCo implements (joint inertia J = I_pivot + armature; damping torque −b q̇; dry
    //! friction that holds the joint until the torque exceeds the friction loss).

    use super::*;

    const MASS: f64 = 1.5;
    const LENGTH: f64 = 0.3;
    const INERTIA_COM: f64 = 0.002;
    const DT: f64 = 0.001;

    struct Pendulum {
        sim: RapierSim,
        link: RigidBodyHandle,
        dof: usize,
    }

    /// A rod of mass m hanging l below a fixed hinge about y.
    fn pendulum(gravity: f64, armature: f64, damping: f64, friction: f64) -> Pendulum {
        let mut sim = RapierSim::new(&WorldSpec {
            dt: DT,
            solver_iterations: 1,
            friction: 0.8,
            gravity,
            robots: vec![],
            boxes: vec![],
            rod: None,
        })
        .unwrap();
        let base = sim
            .bodies
            .insert(RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, 2.0)).build());
        let link = sim.bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(0.0, 0.0, 2.0))
                .additional_mass_properties(MassProperties::new(
                    Vector::new(0.0, 0.0, -LENGTH),
                    MASS,
                    Vector::new(INERTIA_COM, INERTIA_COM, INERTIA_COM),
                ))
                .can_sleep(false)
                .build(),
        );
        sim.multibody_joints
            .insert(base, link, RevoluteJointBuilder::new(Vector::Y), true)
            .unwrap();
        let l = *sim.multibody_joints.rigid_body_link(link).unwrap();
        let mb = sim.multibody_joints.get_multibody_mut(l.multibody).unwrap();
        // The fixed root has no degrees of freedom once forward kinematics has seen it.
        mb.forward_kinematics(&sim.bodies, true);
        mb.damping_mut().fill(0.0);
        let dof = mb.link(l.id).unwrap().assembly_id();
        set_joint_dynamics(mb, dof, armature, damping, friction);
        Pendulum { sim, link, dof }
    }

    impl Pendulum {
        fn multibody(&mut self) -> &mut Multibody {
            let l = *self.sim.multibody_joints.rigid_body_link(self.link).unwrap();
            self.sim.multibody_joints.get_multibody_mut(l.multibody).unwrap()
        }
        fn set(&mut self, angle: f64, rate: f64) {
            let dof = self.dof;
            let mut displacement = vec![0.0; self.multibody().ndofs()];
            displacement[dof] = angle;
            self.multibody().apply_displacements(&displacement);
            let l = *self.sim.multibody_joints.rigid_body_link(self.link).unwrap();
            let mb = self.sim.multibody_joints.get_multibody_mut(l.multibody).unwrap();
            mb.forward_kinematics(&self.sim.bodies, true);
            mb.update_rigid_bodies(&mut self.sim.bodies, true);
            mb.generalized_velocity_mut()[dof] = rate;
        }
        fn angle(&mut self) -> f64 {
            let l = *self.sim.multibody_joints.rigid_body_link(self.link).unwrap();
            self.multibody().link(l.id).unwrap().joint().coords()[3]
        }
        fn rate(&mut self) -> f64 {
            let dof = self.dof;
            self.multibody().generalized_velocity()[dof]
        }
        fn step(&mut self, torque: f64) {
            let rb = &mut self.sim.bodies[self.link];
            rb.reset_torques(false);
            rb.add_torque(Vector::Y * torque, false);
            self.sim.step().unwrap();
        }
    }

    fn pivot_inertia() -> f64 {
        INERTIA_COM + MASS * LENGTH * LENGTH
    }

    /// Period of small oscillations from upward zero crossings of the angle.
    fn period(armature: f64) -> f64 {
        let mut p = pendulum(9.81, armature, 0.0, 0.0);
        p.set(0.05, 0.0);
        let mut crossings = Vec::new();
        let mut previous = p.angle();
        for k in 0..6000 {
            p.step(0.0);
            let angle = p.angle();
            if previous < 0.0 && angle >= 0.0 {
                crossings.push(k as f64 * DT + DT * previous / (previous - angle));
            }
            previous = angle;
        }
        (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64
    }

    #[test]
    fn armature_adds_to_the_joint_inertia() {
        for armature in [0.0, 0.01, 0.05] {
            let expected = 2.0
                * std::f64::consts::PI
                * ((pivot_inertia() + armature) / (MASS * 9.81 * LENGTH)).sqrt();
            let measured = period(armature);
            assert!(
                (measured - expected).abs() < 0.005 * expected,
                "armature {armature}: {measured} vs {expected}"
            );
        }
    }

    #[test]
    fn damping_decays_the_rate_exponentially() {
        let (armature, damping) = (0.01, 0.05);
        let inertia = pivot_inertia() + armature;
        let mut p = pendulum(0.0, armature, damping, 0.0);
        p.set(0.0, 3.0);
        for _ in 0..1000 {
            p.step(0.0);
        }
        let expected = 3.0 * (-damping / inertia * 1.0).exp();
        let rate = p.rate();
        assert!((rate - expected).abs() < 0.01 * expected, "{rate} vs {expected}");
    }

    #[test]
    fn friction_loss_brakes_at_a_constant_torque_and_holds() {
        let (armature, friction) = (0.01, 0.2);
        let inertia = pivot_inertia() + armature;
        let mut p = pendulum(0.0, armature, 0.0, friction);
        p.set(0.0, 2.0);
        for _ in 0..500 {
            p.step(0.0);
        }
        // Coulomb friction: q̇ = q̇0 − (f / J) t until it stops.
        let expected = 2.0 - friction / inertia * 0.5;
        let rate = p.rate();
        assert!((rate - expected).abs() < 0.02 * 2.0, "{rate} vs {expected}");
        for _ in 0..2000 {
            p.step(0.0);
        }
        assert!(p.rate().abs() < 1e-6, "it stops and stays: {}", p.rate());
        // From rest, a torque below the friction loss does not move it; one above accelerates
        // it at (τ − f) / J.
        let start = p.angle();
        for _ in 0..500 {
            p.step(0.8 * friction);
        }
        assert!((p.angle() - start).abs() < 1e-6, "held by friction: {}", p.angle() - start);
        for _ in 0..500 {
            p.step(2.0 * friction);
        }
        let expected = friction / inertia * 0.5;
        assert!((p.rate() - expected).abs() < 0.03 * expected, "{} vs {expected}", p.rate());
    }
}
