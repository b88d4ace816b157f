//! The MJCF text of a simulated world, written from tandem's typed robot model and the
//! [`WorldSpec`]: what the MuJoCo backend ([`crate::mujoco_backend`], feature `mujoco`)
//! compiles. It needs no libmujoco, so it builds and is tested in every configuration; the
//! backend's module documentation says what each element is and why.

use crate::sim::{RodEnd, SimError, WorldSpec, yaw_rotation};
use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use std::fmt::Write as _;
use tandem_follower::Configuration;
use tandem_follower::model::{BodyJoint, Geom, Inertial, Joint, RobotModel, Shape};
use tandem_shared::robot::{JOINT_NAMES, Leg};
/// The integrator the backend writes into every world (see the module documentation).
pub const INTEGRATOR: &str = "implicitfast";

/// Iterations of MuJoCo's noslip post-processor, which makes dry friction hold.
pub const NOSLIP_ITERATIONS: u32 = 10;

/// Most robots one world can hold (one collision bit each, the world's bit aside).
pub const MAX_ROBOTS: usize = 30;

/// rapier's default collider friction, which static boxes have there.
const RAPIER_DEFAULT_FRICTION: f64 = 0.5;

/// The `<option>` element of a world: time step, gravity along −z, integrator, noslip.
pub fn option_xml(dt: f64, gravity: f64) -> String {
    format!(
        "<option timestep=\"{dt}\" gravity=\"0 0 {}\" integrator=\"{INTEGRATOR}\" \
         noslip_iterations=\"{NOSLIP_ITERATIONS}\"/>",
        -gravity
    )
}

/// The `<joint>` element of one hinge with its limits and dynamics.
pub fn joint_xml(name: &str, joint: &Joint) -> String {
    let a = joint.axis.into_inner();
    format!(
        "<joint name=\"{}\" type=\"hinge\" axis=\"{} {} {}\" limited=\"true\" range=\"{} {}\" \
         armature=\"{}\" damping=\"{}\" frictionloss=\"{}\"/>",
        escape(name),
        a.x,
        a.y,
        a.z,
        joint.range.0,
        joint.range.1,
        joint.armature,
        joint.damping,
        joint.friction_loss
    )
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('"', "&quot;").replace('<', "&lt;").replace('>', "&gt;")
}

fn v3(v: &Vector3<f64>) -> String {
    format!("{} {} {}", v.x, v.y, v.z)
}

fn quat(q: &UnitQuaternion<f64>) -> String {
    format!("{} {} {} {}", q.w, q.i, q.j, q.k)
}

pub(crate) fn prefix(robot: usize) -> String {
    format!("r{robot}/")
}

fn foot_leg(geom: &Geom) -> Option<Leg> {
    Leg::ALL.into_iter().find(|l| geom.name == format!("{}_foot", l.prefix()))
}

/// The rod's initial pose, exactly as the rapier backend places it.
fn rod_pose(spec: &WorldSpec) -> Result<Option<Isometry3<f64>>, SimError> {
    let Some(rod) = &spec.rod else { return Ok(None) };
    let robot = spec
        .robots
        .get(rod.robot)
        .ok_or_else(|| SimError::Build("the rod's robot does not exist".into()))?;
    let trunk = Isometry3::from_parts(
        Translation3::from(robot.initial.position),
        robot.initial.orientation,
    );
    let start = trunk * Point3::from(rod.mount);
    let direction = rod
        .direction
        .try_normalize(1e-9)
        .ok_or_else(|| SimError::Build("the rod direction is zero".into()))?;
    let centre = start.coords + direction * (0.5 * rod.length);
    let rotation =
        UnitQuaternion::rotation_between(&Vector3::z(), &direction).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
    Ok(Some(Isometry3::from_parts(Translation3::from(centre), rotation)))
}

/// Trunk inertial with the payload boxes folded in (parallel-axis theorem).
fn trunk_inertial(trunk: &Inertial, payloads: &[crate::sim::PayloadSpec]) -> Inertial {
    let mut parts = vec![(trunk.mass, trunk.com, trunk.inertia)];
    for p in payloads {
        let h = p.half_extents;
        let k = p.mass / 3.0;
        let box_inertia = Matrix3::from_diagonal(&Vector3::new(
            k * (h.y * h.y + h.z * h.z),
            k * (h.x * h.x + h.z * h.z),
            k * (h.x * h.x + h.y * h.y),
        ));
        parts.push((p.mass, p.position, box_inertia));
    }
    let mass: f64 = parts.iter().map(|(m, _, _)| m).sum();
    if mass <= 0.0 {
        return *trunk;
    }
    let com = parts.iter().map(|(m, c, _)| c * *m).sum::<Vector3<f64>>() / mass;
    let inertia = parts
        .iter()
        .map(|(m, c, i)| {
            let d = c - com;
            i + (Matrix3::identity() * d.dot(&d) - d * d.transpose()) * *m
        })
        .sum();
    Inertial { mass, com, inertia }
}

fn inertial_xml(inertial: &Inertial) -> String {
    let i = &inertial.inertia;
    format!(
        "<inertial pos=\"{}\" mass=\"{}\" fullinertia=\"{} {} {} {} {} {}\"/>",
        v3(&inertial.com),
        inertial.mass,
        i[(0, 0)],
        i[(1, 1)],
        i[(2, 2)],
        i[(0, 1)],
        i[(0, 2)],
        i[(1, 2)]
    )
}

fn shape_xml(shape: &Shape) -> String {
    match *shape {
        Shape::Sphere { radius } => format!("type=\"sphere\" size=\"{radius}\""),
        Shape::Box { half_extents: h } => format!("type=\"box\" size=\"{}\"", v3(&h)),
        Shape::Cylinder { radius, half_length } => {
            format!("type=\"cylinder\" size=\"{radius} {half_length}\"")
        }
        Shape::Capsule { radius, half_length } => {
            format!("type=\"capsule\" size=\"{radius} {half_length}\"")
        }
    }
}

/// Collision bits of robot `r`: its own type bit, and affinity for the world and other robots.
fn robot_collision_bits(r: usize, robots: usize) -> (u32, u32) {
    let own = 1u32 << (r + 1);
    let all_robots: u32 = (0..robots).map(|i| 1u32 << (i + 1)).sum();
    (own, 1 | (all_robots & !own))
}

/// The MJCF text of a world (see the module documentation for what it contains and why).
pub fn world_mjcf(spec: &WorldSpec) -> Result<String, SimError> {
    if !(spec.dt > 0.0 && spec.dt <= 0.01) {
        return Err(SimError::Build(format!("time step {} s is outside (0, 0.01]", spec.dt)));
    }
    if !(spec.gravity.is_finite() && spec.friction.is_finite() && spec.friction > 0.0) {
        return Err(SimError::Build("gravity and friction must be finite, friction > 0".into()));
    }
    if spec.robots.len() > MAX_ROBOTS {
        return Err(SimError::Build(format!(
            "the MuJoCo backend holds at most {MAX_ROBOTS} robots, not {}",
            spec.robots.len()
        )));
    }
    let mu = spec.friction;
    let mut x = String::new();
    let _ = writeln!(x, "<mujoco model=\"tandem\">");
    let _ = writeln!(x, "  <compiler angle=\"radian\" inertiafromgeom=\"false\"/>");
    let _ = writeln!(x, "  {}", option_xml(spec.dt, spec.gravity));
    let _ = writeln!(x, "  <worldbody>");
    let _ = writeln!(
        x,
        "    <geom name=\"floor\" type=\"plane\" size=\"0 0 1\" friction=\"{mu} 0.005 0.0001\" \
         condim=\"3\" contype=\"1\" conaffinity=\"0\"/>"
    );
    // As in rapier, a box has rapier's default friction and a pair the mean of the two; MuJoCo
    // gets that for feet on boxes by giving the box the mean and priority.
    let box_mu = 0.5 * (mu + RAPIER_DEFAULT_FRICTION);
    for (i, b) in spec.boxes.iter().enumerate() {
        let _ = writeln!(
            x,
            "    <geom name=\"box{i}\" type=\"box\" size=\"{}\" pos=\"{}\" quat=\"{}\" \
             friction=\"{box_mu} 0.005 0.0001\" priority=\"1\" condim=\"3\" contype=\"1\" \
             conaffinity=\"0\"/>",
            v3(&b.half_extents),
            v3(&b.position),
            quat(&yaw_rotation(b.yaw))
        );
    }
    // Rod mount sites per robot.
    let mut mount_sites: Vec<Vec<(String, Vector3<f64>)>> = vec![Vec::new(); spec.robots.len()];
    if let Some(rod) = &spec.rod {
        mount_sites
            .get_mut(rod.robot)
            .ok_or_else(|| SimError::Build("the rod's robot does not exist".into()))?
            .push(("rod_mount".into(), rod.mount));
        if let RodEnd::Robot { robot, mount } = rod.end {
            if robot == rod.robot {
                return Err(SimError::Build("the rod joins a robot to itself".into()));
            }
            mount_sites
                .get_mut(robot)
                .ok_or_else(|| SimError::Build("the rod's far robot does not exist".into()))?
                .push(("rod_end_mount".into(), mount));
        }
    }
    for (r, sites) in mount_sites.iter().enumerate() {
        write_robot(&mut x, r, spec, sites)?;
    }
    if let (Some(rod), Some(pose)) = (&spec.rod, rod_pose(spec)?) {
        if !(rod.length > 0.0 && rod.radius > 0.0 && rod.mass > 0.0) {
            return Err(SimError::Build("the rod needs a positive length, radius and mass".into()));
        }
        let half = 0.5 * rod.length;
        let transverse = rod.mass * rod.length * rod.length / 12.0;
        let _ = writeln!(
            x,
            "    <body name=\"rod\" pos=\"{}\" quat=\"{}\">",
            v3(&pose.translation.vector),
            quat(&pose.rotation)
        );
        let _ = writeln!(x, "      <freejoint name=\"rod/free\"/>");
        let _ = writeln!(
            x,
            "      <inertial pos=\"0 0 0\" mass=\"{}\" diaginertia=\"{transverse} {transverse} {}\"/>",
            rod.mass,
            0.5 * rod.mass * rod.radius * rod.radius
        );
        let _ = writeln!(
            x,
            "      <geom name=\"rod\" type=\"capsule\" size=\"{} {half}\" contype=\"0\" \
             conaffinity=\"0\"/>",
            rod.radius
        );
        let _ = writeln!(x, "      <site name=\"rod/end0\" pos=\"0 0 {}\"/>", -half);
        let _ = writeln!(x, "      <site name=\"rod/end1\" pos=\"0 0 {half}\"/>");
        let _ = writeln!(x, "    </body>");
    }
    let _ = writeln!(x, "  </worldbody>");
    let _ = writeln!(x, "  <actuator>");
    for (r, robot) in spec.robots.iter().enumerate() {
        let p = prefix(r);
        for name in JOINT_NAMES {
            let (_, joint) = robot
                .model
                .hinges()
                .find(|(_, j)| j.name == name)
                .ok_or_else(|| SimError::Build(format!("the model has no joint '{name}'")))?;
            let limit = joint.torque_limit;
            if !(limit.is_finite() && limit > 0.0) {
                return Err(SimError::Build(format!("joint '{name}' has no torque limit")));
            }
            let _ = writeln!(
                x,
                "    <motor name=\"{}\" joint=\"{}\" gear=\"1\" ctrllimited=\"true\" \
                 ctrlrange=\"{} {limit}\"/>",
                escape(&format!("{p}{name}")),
                escape(&format!("{p}{name}")),
                -limit
            );
        }
    }
    let _ = writeln!(x, "  </actuator>");
    if let Some(rod) = &spec.rod {
        // A time constant of 2·dt: the stiffest MuJoCo keeps stable.
        let solref = format!("{} 1", 2.0 * spec.dt);
        let _ = writeln!(x, "  <equality>");
        let _ = writeln!(
            x,
            "    <connect name=\"rod/joint0\" site1=\"rod/end0\" site2=\"{}rod_mount\" \
             solref=\"{solref}\"/>",
            prefix(rod.robot)
        );
        if let RodEnd::Robot { robot, .. } = rod.end {
            let _ = writeln!(
                x,
                "    <connect name=\"rod/joint1\" site1=\"rod/end1\" site2=\"{}rod_end_mount\" \
                 solref=\"{solref}\"/>",
                prefix(robot)
            );
        }
        let _ = writeln!(x, "  </equality>");
    }
    let _ = writeln!(x, "</mujoco>");
    Ok(x)
}

fn write_robot(
    x: &mut String,
    r: usize,
    spec: &WorldSpec,
    sites: &[(String, Vector3<f64>)],
) -> Result<(), SimError> {
    let robot = &spec.robots[r];
    let model: &RobotModel = &robot.model;
    if model.bodies.is_empty() || model.bodies[0].parent.is_some() {
        return Err(SimError::Build(format!("robot '{}': the model has no root body", robot.name)));
    }
    if !matches!(model.bodies[0].joint, BodyJoint::Free) {
        return Err(SimError::Build(format!("robot '{}': the root is not free", robot.name)));
    }
    let (contype, conaffinity) = robot_collision_bits(r, spec.robots.len());
    let collision = format!("contype=\"{contype}\" conaffinity=\"{conaffinity}\"");
    let p = prefix(r);
    let mu = spec.friction;
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); model.bodies.len()];
    for (i, body) in model.bodies.iter().enumerate().skip(1) {
        match body.parent {
            Some(parent) if parent < i => children[parent].push(i),
            _ => {
                return Err(SimError::Build(format!(
                    "robot '{}': body '{}' does not follow its parent",
                    robot.name, body.name
                )));
            }
        }
    }
    fn write_body(
        x: &mut String,
        i: usize,
        depth: usize,
        ctx: &BodyContext<'_>,
        children: &[Vec<usize>],
    ) -> Result<(), SimError> {
        let body = &ctx.model.bodies[i];
        let indent = "  ".repeat(depth + 2);
        let (pos, orientation) = if i == 0 {
            (ctx.initial.position, ctx.initial.orientation)
        } else {
            (body.position, body.orientation)
        };
        let _ = writeln!(
            x,
            "{indent}<body name=\"{}\" pos=\"{}\" quat=\"{}\">",
            escape(&format!("{}{}", ctx.prefix, body.name)),
            v3(&pos),
            quat(&orientation)
        );
        match &body.joint {
            BodyJoint::Free => {
                if i != 0 {
                    return Err(SimError::Build(format!(
                        "body '{}': only the root may be free",
                        body.name
                    )));
                }
                let _ = writeln!(x, "{indent}  <freejoint name=\"{}root\"/>", ctx.prefix);
            }
            BodyJoint::Hinge(joint) => {
                let _ = writeln!(
                    x,
                    "{indent}  {}",
                    joint_xml(&format!("{}{}", ctx.prefix, joint.name), joint)
                );
            }
        }
        let inertial =
            if i == 0 { trunk_inertial(&body.inertial, ctx.payloads) } else { body.inertial };
        let _ = writeln!(x, "{indent}  {}", inertial_xml(&inertial));
        for (g, geom) in body.geoms.iter().enumerate() {
            let name = if geom.name.is_empty() {
                format!("{}{}_geom{g}", ctx.prefix, body.name)
            } else {
                format!("{}{}", ctx.prefix, geom.name)
            };
            // Feet: the scenario's μ, MuJoCo's default (stiff) contact, sliding friction only.
            let contact = if foot_leg(geom).is_some() {
                format!("friction=\"{} 0.005 0.0001\" condim=\"3\"", ctx.mu)
            } else {
                let f = geom.contact.friction;
                format!(
                    "friction=\"{} {} {}\" condim=\"{}\"",
                    f[0], f[1], f[2], geom.contact.condim
                )
            };
            let _ = writeln!(
                x,
                "{indent}  <geom name=\"{}\" {} pos=\"{}\" quat=\"{}\" {contact} {}/>",
                escape(&name),
                shape_xml(&geom.shape),
                v3(&geom.position),
                quat(&geom.orientation),
                ctx.collision
            );
        }
        if i == 0 {
            for (k, payload) in ctx.payloads.iter().enumerate() {
                let _ = writeln!(
                    x,
                    "{indent}  <geom name=\"{}payload{k}\" type=\"box\" size=\"{}\" pos=\"{}\" {}/>",
                    ctx.prefix,
                    v3(&payload.half_extents),
                    v3(&payload.position),
                    ctx.collision
                );
            }
            for (name, position) in ctx.sites {
                let _ = writeln!(
                    x,
                    "{indent}  <site name=\"{}{name}\" pos=\"{}\"/>",
                    ctx.prefix,
                    v3(position)
                );
            }
        }
        for &c in &children[i] {
            write_body(x, c, depth + 1, ctx, children)?;
        }
        let _ = writeln!(x, "{indent}</body>");
        Ok(())
    }
    let ctx = BodyContext {
        model,
        initial: &robot.initial,
        payloads: &robot.payloads,
        sites,
        prefix: &p,
        mu,
        collision: &collision,
    };
    write_body(x, 0, 0, &ctx, &children)
}

struct BodyContext<'a> {
    model: &'a RobotModel,
    initial: &'a Configuration,
    payloads: &'a [crate::sim::PayloadSpec],
    sites: &'a [(String, Vector3<f64>)],
    prefix: &'a str,
    mu: f64,
    collision: &'a str,
}
