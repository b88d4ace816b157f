//! tandem's MJCF parser: the subset of MuJoCo's XML format that a robot description needs.
//!
//! Supported: `<compiler angle="radian">`, `<option gravity>`, nested `<default>` classes for
//! `joint`, `geom`, `motor` and `site` (with `class` and `childclass` resolved as MuJoCo does),
//! one root `<body>` with a `<freejoint>`, hinge `<joint>`s through the body origin, `<inertial>`
//! with `diaginertia` (+ `quat`) or `fullinertia`, primitive `<geom>`s (sphere, box, cylinder,
//! capsule) with contact parameters, `<site>`s, `<motor>` actuators (their `ctrlrange` is the
//! joint's torque limit), `<custom><numeric name="velocity_limit/JOINT">` and `<keyframe>`.
//!
//! Anything else (an unknown element or attribute, a mesh, a missing limit, a malformed number)
//! is rejected with an error that names the file, the line, the element and the problem: a
//! description that the controller and the simulators read must not be half understood.

use super::{Body, BodyJoint, Contact, Geom, Inertial, Joint, Keyframe, RobotModel, Shape, Site};
use nalgebra::{Matrix3, Quaternion, Unit, UnitQuaternion, Vector3};
use roxmltree::{Document, Node};
use std::collections::HashMap;

/// Why a robot description was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read.
    #[error("cannot read model file {path}: {source}")]
    Io {
        /// The path given.
        path: String,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The text is not well-formed XML.
    #[error("{origin}: not well-formed XML: {source}")]
    Xml {
        /// File name or description of the text.
        origin: String,
        /// The XML parser's error (it carries the position).
        source: roxmltree::Error,
    },
    /// An element is not what tandem expects.
    #[error("{origin}:{line}:{column}: {element}: {problem}")]
    Invalid {
        /// File name or description of the text.
        origin: String,
        /// 1-based line of the element.
        line: u32,
        /// 1-based column of the element.
        column: u32,
        /// The element, e.g. `<joint name="FL_hip_joint">`.
        element: String,
        /// What is wrong.
        problem: String,
    },
    /// The description parses but does not have the structure a consumer needs.
    #[error("{origin}: {problem}")]
    Structure {
        /// Model name or file.
        origin: String,
        /// What is wrong.
        problem: String,
    },
}

/// Parses an MJCF document. `origin` names it in error messages (usually the file path).
pub fn parse(text: &str, origin: &str) -> Result<RobotModel, ModelError> {
    let doc = Document::parse(text)
        .map_err(|source| ModelError::Xml { origin: origin.to_string(), source })?;
    Parser { doc: &doc, origin, defaults: HashMap::new() }.model()
}

/// Attributes each element kind may carry (besides `class` where classes apply).
const JOINT_ATTRS: &[&str] =
    &["name", "type", "axis", "range", "damping", "armature", "frictionloss", "pos", "limited"];
const GEOM_ATTRS: &[&str] =
    &["name", "type", "size", "pos", "quat", "friction", "condim", "priority", "solimp", "margin"];
const MOTOR_ATTRS: &[&str] = &["name", "joint", "ctrlrange", "ctrllimited"];
const SITE_ATTRS: &[&str] = &["name", "pos", "quat"];

/// Prefix of the custom numerics that carry joint velocity limits.
const VELOCITY_LIMIT_PREFIX: &str = "velocity_limit/";

#[derive(Debug, Default)]
struct DefaultClass {
    parent: Option<String>,
    /// Element kind → attribute name → value.
    attributes: HashMap<String, HashMap<String, String>>,
}

struct Parser<'a, 'input> {
    doc: &'a Document<'input>,
    origin: &'a str,
    defaults: HashMap<String, DefaultClass>,
}

/// An element together with the default class its attributes fall back to.
#[derive(Clone, Copy)]
struct Element<'a, 'input> {
    node: Node<'a, 'input>,
    class: Option<&'a str>,
}

impl<'a, 'input> Parser<'a, 'input> {
    fn error(&self, node: Node<'_, '_>, problem: impl Into<String>) -> ModelError {
        let pos = self.doc.text_pos_at(node.range().start);
        let name = node.attribute("name").map(|n| format!(" name=\"{n}\"")).unwrap_or_default();
        ModelError::Invalid {
            origin: self.origin.to_string(),
            line: pos.row,
            column: pos.col,
            element: format!("<{}{}>", node.tag_name().name(), name),
            problem: problem.into(),
        }
    }

    fn structure(&self, problem: impl Into<String>) -> ModelError {
        ModelError::Structure { origin: self.origin.to_string(), problem: problem.into() }
    }

    fn check_attributes(&self, node: Node<'_, '_>, allowed: &[&str]) -> Result<(), ModelError> {
        for a in node.attributes() {
            if !allowed.contains(&a.name()) {
                return Err(self.error(
                    node,
                    format!(
                        "unsupported attribute '{}' (allowed: {})",
                        a.name(),
                        allowed.join(", ")
                    ),
                ));
            }
        }
        Ok(())
    }

    fn model(mut self) -> Result<RobotModel, ModelError> {
        let root = self.doc.root_element();
        if root.tag_name().name() != "mujoco" {
            return Err(self.error(root, "the root element must be <mujoco>"));
        }
        self.check_attributes(root, &["model"])?;
        let mut model = RobotModel {
            name: root.attribute("model").unwrap_or("robot").to_string(),
            gravity: Vector3::new(0.0, 0.0, -9.81),
            bodies: Vec::new(),
            keyframes: Vec::new(),
        };
        let mut motors = Vec::new();
        let mut numerics = Vec::new();
        let mut keys = Vec::new();
        let mut worldbody = None;
        for child in elements(root) {
            match child.tag_name().name() {
                "compiler" => self.compiler(child)?,
                "option" => {
                    self.check_attributes(child, &["gravity"])?;
                    if let Some(g) = self.vector3(child, child.attribute("gravity"), "gravity")? {
                        model.gravity = g;
                    }
                }
                "default" => self.default_class(child, None)?,
                "worldbody" => worldbody = Some(child),
                "actuator" => motors.extend(elements(child).map(|n| (n, child))),
                "custom" => numerics.extend(elements(child)),
                "keyframe" => keys.extend(elements(child)),
                other => {
                    return Err(self.error(child, format!("unsupported element <{other}>")));
                }
            }
        }
        // Defaults first: bodies may refer to classes declared after them in the file.
        let worldbody = worldbody.ok_or_else(|| self.error(root, "no <worldbody>"))?;
        self.check_attributes(worldbody, &[])?;
        let mut roots = elements(worldbody);
        let root_body = roots.next().ok_or_else(|| self.error(worldbody, "no <body>"))?;
        if let Some(extra) = roots.next() {
            return Err(self.error(extra, "the robot must have exactly one root <body>"));
        }
        self.body(root_body, None, None, &mut model.bodies)?;
        self.motors(&motors, &mut model)?;
        self.velocity_limits(&numerics, &mut model)?;
        for key in keys {
            model.keyframes.push(self.keyframe(key, &model)?);
        }
        Ok(model)
    }

    fn compiler(&self, node: Node<'_, '_>) -> Result<(), ModelError> {
        self.check_attributes(node, &["angle", "autolimits"])?;
        match node.attribute("angle") {
            Some("radian") => Ok(()),
            _ => Err(self.error(node, "angle=\"radian\" is required (all angles are in radians)")),
        }
    }

    fn default_class(
        &mut self,
        node: Node<'_, '_>,
        parent: Option<&str>,
    ) -> Result<(), ModelError> {
        self.check_attributes(node, &["class"])?;
        let name = match (node.attribute("class"), parent) {
            (Some(c), _) => c.to_string(),
            (None, None) => "main".to_string(),
            (None, Some(_)) => return Err(self.error(node, "a nested <default> needs a class")),
        };
        if self.defaults.contains_key(&name) {
            return Err(self.error(node, format!("default class '{name}' is declared twice")));
        }
        let mut class = DefaultClass { parent: parent.map(str::to_string), ..Default::default() };
        let mut nested = Vec::new();
        for child in elements(node) {
            let kind = child.tag_name().name();
            let allowed = match kind {
                "joint" => JOINT_ATTRS,
                "geom" => GEOM_ATTRS,
                "motor" => MOTOR_ATTRS,
                "site" => SITE_ATTRS,
                "default" => {
                    nested.push(child);
                    continue;
                }
                other => {
                    return Err(
                        self.error(child, format!("unsupported element <{other}> in <default>"))
                    );
                }
            };
            self.check_attributes(child, allowed)?;
            if child.attribute("name").is_some() {
                return Err(self.error(child, "defaults cannot carry a name"));
            }
            let attrs = class.attributes.entry(kind.to_string()).or_default();
            for a in child.attributes() {
                attrs.insert(a.name().to_string(), a.value().to_string());
            }
        }
        self.defaults.insert(name.clone(), class);
        for child in nested {
            self.default_class(child, Some(&name))?;
        }
        Ok(())
    }

    /// The element's attribute, else the value its default class chain gives.
    fn attr<'s>(&'s self, e: Element<'s, '_>, name: &str) -> Option<&'s str> {
        if let Some(v) = e.node.attribute(name) {
            return Some(v);
        }
        let kind = e.node.tag_name().name();
        let mut class = Some(e.class.unwrap_or("main"));
        while let Some(c) = class {
            let d = self.defaults.get(c)?;
            if let Some(v) = d.attributes.get(kind).and_then(|a| a.get(name)) {
                return Some(v.as_str());
            }
            class = d.parent.as_deref();
        }
        None
    }

    /// Resolves an element's class: its own `class`, else the enclosing `childclass`.
    fn element<'s>(
        &'s self,
        node: Node<'s, 'input>,
        childclass: Option<&'s str>,
    ) -> Result<Element<'s, 'input>, ModelError> {
        let class = node.attribute("class").or(childclass);
        if let Some(c) = class
            && !self.defaults.contains_key(c)
        {
            return Err(self.error(node, format!("unknown default class '{c}'")));
        }
        Ok(Element { node, class })
    }

    fn body(
        &self,
        node: Node<'a, 'input>,
        parent: Option<usize>,
        childclass: Option<&'a str>,
        bodies: &mut Vec<Body>,
    ) -> Result<(), ModelError> {
        if node.tag_name().name() != "body" {
            return Err(self.error(node, "expected <body>"));
        }
        self.check_attributes(node, &["name", "pos", "quat", "childclass"])?;
        let name = self.required(node, node.attribute("name"), "name")?.to_string();
        if bodies.iter().any(|b| b.name == name) {
            return Err(self.error(node, format!("body name '{name}' is used twice")));
        }
        let childclass = match node.attribute("childclass") {
            Some(c) if !self.defaults.contains_key(c) => {
                return Err(self.error(node, format!("unknown default class '{c}'")));
            }
            Some(c) => Some(c),
            None => childclass,
        };
        let mut body = Body {
            name,
            parent,
            position: self.vector3(node, node.attribute("pos"), "pos")?.unwrap_or_default(),
            orientation: self.quaternion(node, node.attribute("quat"))?,
            inertial: Inertial { mass: 0.0, com: Vector3::zeros(), inertia: Matrix3::zeros() },
            joint: BodyJoint::Free,
            geoms: Vec::new(),
            sites: Vec::new(),
        };
        let mut inertial = None;
        let mut joint = None;
        let mut children = Vec::new();
        for child in elements(node) {
            match child.tag_name().name() {
                "inertial" => {
                    if inertial.is_some() {
                        return Err(self.error(child, "a body has at most one <inertial>"));
                    }
                    inertial = Some(self.inertial(child)?);
                }
                "freejoint" | "joint" => {
                    if joint.is_some() {
                        return Err(self.error(child, "tandem supports one joint per body"));
                    }
                    joint = Some(self.joint(self.element(child, childclass)?)?);
                }
                "geom" => body.geoms.push(self.geom(self.element(child, childclass)?)?),
                "site" => body.sites.push(self.site(self.element(child, childclass)?)?),
                "body" => children.push(child),
                other => {
                    return Err(
                        self.error(child, format!("unsupported element <{other}> in <body>"))
                    );
                }
            }
        }
        body.inertial = inertial.ok_or_else(|| self.error(node, "missing <inertial>"))?;
        body.joint = match (joint, parent) {
            (Some(j @ BodyJoint::Free), None) | (Some(j @ BodyJoint::Hinge(_)), Some(_)) => j,
            (None, None) | (Some(BodyJoint::Hinge(_)), None) => {
                return Err(self.error(node, "the root body needs a <freejoint>"));
            }
            (Some(BodyJoint::Free), Some(_)) => {
                return Err(self.error(node, "only the root body may have a free joint"));
            }
            (None, Some(_)) => {
                return Err(self.error(node, "bodies welded to their parent are not supported"));
            }
        };
        let index = bodies.len();
        bodies.push(body);
        for child in children {
            self.body(child, Some(index), childclass, bodies)?;
        }
        Ok(())
    }

    fn inertial(&self, node: Node<'_, '_>) -> Result<Inertial, ModelError> {
        self.check_attributes(node, &["pos", "quat", "mass", "diaginertia", "fullinertia"])?;
        let mass =
            self.required(node, self.scalar(node, node.attribute("mass"), "mass")?, "mass")?;
        if mass <= 0.0 {
            return Err(self.error(node, format!("mass must be positive, got {mass}")));
        }
        let com = self.required(node, self.vector3(node, node.attribute("pos"), "pos")?, "pos")?;
        let inertia = match (node.attribute("diaginertia"), node.attribute("fullinertia")) {
            (Some(d), None) => {
                let d = self.floats::<3>(node, d, "diaginertia")?;
                let r = self.quaternion(node, node.attribute("quat"))?.to_rotation_matrix();
                r.matrix() * Matrix3::from_diagonal(&Vector3::from(d)) * r.matrix().transpose()
            }
            (None, Some(f)) => {
                if node.attribute("quat").is_some() {
                    return Err(self.error(node, "quat cannot be combined with fullinertia"));
                }
                let [xx, yy, zz, xy, xz, yz] = self.floats::<6>(node, f, "fullinertia")?;
                Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
            }
            _ => {
                return Err(
                    self.error(node, "exactly one of diaginertia and fullinertia is required")
                );
            }
        };
        let eig = inertia.symmetric_eigenvalues();
        let (a, b, c) = (eig[0], eig[1], eig[2]);
        if eig.min() <= 0.0 || a + b < c || b + c < a || a + c < b {
            return Err(self.error(
                node,
                "the inertia is not positive definite or violates the triangle inequality",
            ));
        }
        Ok(Inertial { mass, com, inertia })
    }

    fn joint(&self, e: Element<'_, '_>) -> Result<BodyJoint, ModelError> {
        let node = e.node;
        if node.tag_name().name() == "freejoint" {
            self.check_attributes(node, &["name"])?;
            return Ok(BodyJoint::Free);
        }
        self.check_attributes(node, &[JOINT_ATTRS, &["class"]].concat())?;
        let name = self.required(node, node.attribute("name"), "name")?.to_string();
        match self.attr(e, "type").unwrap_or("hinge") {
            "hinge" => {}
            "free" => return Ok(BodyJoint::Free),
            other => {
                return Err(self.error(
                    node,
                    format!("joint type '{other}' is not supported (hinge or free)"),
                ));
            }
        }
        if let Some(p) = self.vector3(node, self.attr(e, "pos"), "pos")?
            && p.norm() > 0.0
        {
            return Err(self.error(node, "joints must pass through the body origin (pos 0 0 0)"));
        }
        let axis = self.vector3(node, self.attr(e, "axis"), "axis")?.unwrap_or(Vector3::z());
        let axis =
            Unit::try_new(axis, 1e-9).ok_or_else(|| self.error(node, "axis has zero length"))?;
        let [lo, hi] = self.required(
            node,
            self.attr(e, "range").map(|r| self.floats::<2>(node, r, "range")).transpose()?,
            "range",
        )?;
        if lo >= hi {
            return Err(
                self.error(node, format!("range lower bound {lo} is not below upper bound {hi}"))
            );
        }
        let non_negative = |attr: &str| -> Result<f64, ModelError> {
            let v = self.scalar(node, self.attr(e, attr), attr)?.unwrap_or(0.0);
            if v < 0.0 {
                return Err(self.error(node, format!("{attr} must not be negative, got {v}")));
            }
            Ok(v)
        };
        Ok(BodyJoint::Hinge(Joint {
            name,
            axis,
            range: (lo, hi),
            velocity_limit: f64::NAN,
            torque_limit: f64::NAN,
            armature: non_negative("armature")?,
            damping: non_negative("damping")?,
            friction_loss: non_negative("frictionloss")?,
        }))
    }

    fn geom(&self, e: Element<'_, '_>) -> Result<Geom, ModelError> {
        let node = e.node;
        self.check_attributes(node, &[GEOM_ATTRS, &["class"]].concat())?;
        let size =
            self.attr(e, "size").ok_or_else(|| self.error(node, "missing attribute 'size'"))?;
        let positive = |values: &[f64]| -> Result<(), ModelError> {
            match values.iter().find(|v| **v <= 0.0) {
                Some(v) => Err(self.error(node, format!("size values must be positive, got {v}"))),
                None => Ok(()),
            }
        };
        let shape = match self.attr(e, "type").unwrap_or("sphere") {
            "sphere" => {
                let [radius] = self.floats::<1>(node, size, "size")?;
                positive(&[radius])?;
                Shape::Sphere { radius }
            }
            "box" => {
                let h = self.floats::<3>(node, size, "size")?;
                positive(&h)?;
                Shape::Box { half_extents: Vector3::from(h) }
            }
            kind @ ("cylinder" | "capsule") => {
                let [radius, half_length] = self.floats::<2>(node, size, "size")?;
                positive(&[radius, half_length])?;
                if kind == "cylinder" {
                    Shape::Cylinder { radius, half_length }
                } else {
                    Shape::Capsule { radius, half_length }
                }
            }
            other => {
                return Err(self.error(
                    node,
                    format!(
                        "geom type '{other}' is not supported (sphere, box, cylinder, capsule)"
                    ),
                ));
            }
        };
        let friction = match self.attr(e, "friction") {
            None => [1.0, 0.005, 0.0001],
            Some(text) => {
                let values = self.float_list(node, text, "friction")?;
                let defaults = [1.0, 0.005, 0.0001];
                if values.is_empty() || values.len() > 3 || values.iter().any(|v| *v < 0.0) {
                    return Err(self.error(node, "friction takes 1 to 3 non-negative numbers"));
                }
                std::array::from_fn(|i| values.get(i).copied().unwrap_or(defaults[i]))
            }
        };
        let condim = match self.attr(e, "condim").unwrap_or("3") {
            "1" => 1,
            "3" => 3,
            "4" => 4,
            "6" => 6,
            other => {
                return Err(self.error(node, format!("condim must be 1, 3, 4 or 6, got '{other}'")));
            }
        };
        let priority = match self.attr(e, "priority") {
            None => 0,
            Some(p) => p
                .trim()
                .parse()
                .map_err(|_| self.error(node, format!("priority must be an integer, got '{p}'")))?,
        };
        let solimp = match self.attr(e, "solimp") {
            None => None,
            Some(text) => {
                let values = self.float_list(node, text, "solimp")?;
                if values.len() < 3 || values.len() > 5 {
                    return Err(self.error(node, "solimp takes 3 to 5 numbers"));
                }
                let defaults = [0.9, 0.95, 0.001, 0.5, 2.0];
                Some(std::array::from_fn(|i| values.get(i).copied().unwrap_or(defaults[i])))
            }
        };
        Ok(Geom {
            name: node.attribute("name").unwrap_or_default().to_string(),
            shape,
            position: self.vector3(node, self.attr(e, "pos"), "pos")?.unwrap_or_default(),
            orientation: self.quaternion(node, self.attr(e, "quat"))?,
            contact: Contact {
                friction,
                condim,
                priority,
                solimp,
                margin: self.scalar(node, self.attr(e, "margin"), "margin")?.unwrap_or(0.0),
            },
        })
    }

    fn site(&self, e: Element<'_, '_>) -> Result<Site, ModelError> {
        let node = e.node;
        self.check_attributes(node, &[SITE_ATTRS, &["class"]].concat())?;
        Ok(Site {
            name: self.required(node, node.attribute("name"), "name")?.to_string(),
            position: self.vector3(node, self.attr(e, "pos"), "pos")?.unwrap_or_default(),
            orientation: self.quaternion(node, self.attr(e, "quat"))?,
        })
    }

    fn motors(
        &self,
        motors: &[(Node<'_, '_>, Node<'_, '_>)],
        model: &mut RobotModel,
    ) -> Result<(), ModelError> {
        let mut seen = vec![false; model.bodies.len()];
        for (node, parent) in motors {
            if parent.attributes().len() > 0 {
                return Err(self.error(*parent, "<actuator> takes no attributes"));
            }
            if node.tag_name().name() != "motor" {
                return Err(self.error(
                    *node,
                    format!("unsupported actuator <{}> (only <motor>)", node.tag_name().name()),
                ));
            }
            let e = self.element(*node, None)?;
            self.check_attributes(*node, &[MOTOR_ATTRS, &["class"]].concat())?;
            let joint_name = self.required(*node, node.attribute("joint"), "joint")?;
            let (index, joint) = model
                .bodies
                .iter_mut()
                .enumerate()
                .find_map(|(i, b)| match &mut b.joint {
                    BodyJoint::Hinge(j) if j.name == joint_name => Some((i, j)),
                    _ => None,
                })
                .ok_or_else(|| self.error(*node, format!("no hinge joint named '{joint_name}'")))?;
            if std::mem::replace(&mut seen[index], true) {
                return Err(self.error(*node, format!("joint '{joint_name}' has a second motor")));
            }
            let range = self
                .attr(e, "ctrlrange")
                .ok_or_else(|| self.error(*node, "missing attribute 'ctrlrange'"))?;
            let [lo, hi] = self.floats::<2>(*node, range, "ctrlrange")?;
            if hi <= 0.0 || (lo + hi).abs() > 1e-12 * hi {
                return Err(self.error(
                    *node,
                    format!("ctrlrange must be symmetric about zero, got [{lo}, {hi}]"),
                ));
            }
            joint.torque_limit = hi;
        }
        if let Some((_, j)) = model.hinges().find(|(_, j)| j.torque_limit.is_nan()) {
            return Err(
                self.structure(format!("joint '{}' has no <motor> (its torque limit)", j.name))
            );
        }
        Ok(())
    }

    fn velocity_limits(
        &self,
        numerics: &[Node<'_, '_>],
        model: &mut RobotModel,
    ) -> Result<(), ModelError> {
        for node in numerics {
            if node.tag_name().name() != "numeric" {
                return Err(self.error(
                    *node,
                    format!("unsupported element <{}> in <custom>", node.tag_name().name()),
                ));
            }
            self.check_attributes(*node, &["name", "data"])?;
            let name = self.required(*node, node.attribute("name"), "name")?;
            let joint_name = name.strip_prefix(VELOCITY_LIMIT_PREFIX).ok_or_else(|| {
                self.error(
                    *node,
                    format!(
                        "unknown custom numeric '{name}' (expected '{VELOCITY_LIMIT_PREFIX}JOINT')"
                    ),
                )
            })?;
            let data = self.required(*node, node.attribute("data"), "data")?;
            let [limit] = self.floats::<1>(*node, data, "data")?;
            if limit <= 0.0 {
                return Err(
                    self.error(*node, format!("a velocity limit must be positive, got {limit}"))
                );
            }
            let joint = model
                .bodies
                .iter_mut()
                .find_map(|b| match &mut b.joint {
                    BodyJoint::Hinge(j) if j.name == joint_name => Some(j),
                    _ => None,
                })
                .ok_or_else(|| self.error(*node, format!("no hinge joint named '{joint_name}'")))?;
            if !joint.velocity_limit.is_nan() {
                return Err(
                    self.error(*node, format!("joint '{joint_name}' has a second velocity limit"))
                );
            }
            joint.velocity_limit = limit;
        }
        if let Some((_, j)) = model.hinges().find(|(_, j)| j.velocity_limit.is_nan()) {
            return Err(self.structure(format!(
                "joint '{}' has no velocity limit (<custom><numeric name=\"{VELOCITY_LIMIT_PREFIX}{}\">)",
                j.name, j.name
            )));
        }
        Ok(())
    }

    fn keyframe(&self, node: Node<'_, '_>, model: &RobotModel) -> Result<Keyframe, ModelError> {
        if node.tag_name().name() != "key" {
            return Err(self.error(node, "expected <key>"));
        }
        self.check_attributes(node, &["name", "qpos"])?;
        let name = self.required(node, node.attribute("name"), "name")?.to_string();
        let qpos =
            self.float_list(node, self.required(node, node.attribute("qpos"), "qpos")?, "qpos")?;
        let nq = 7 + model.hinges().count();
        if qpos.len() != nq {
            return Err(
                self.error(node, format!("qpos has {} numbers, the model needs {nq}", qpos.len()))
            );
        }
        Ok(Keyframe { name, qpos })
    }

    fn required<T>(
        &self,
        node: Node<'_, '_>,
        value: Option<T>,
        attr: &str,
    ) -> Result<T, ModelError> {
        value.ok_or_else(|| self.error(node, format!("missing attribute '{attr}'")))
    }

    fn float_list(
        &self,
        node: Node<'_, '_>,
        text: &str,
        attr: &str,
    ) -> Result<Vec<f64>, ModelError> {
        text.split_whitespace()
            .map(|t| match t.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(self.error(node, format!("{attr}: '{t}' is not a finite number"))),
            })
            .collect()
    }

    fn floats<const N: usize>(
        &self,
        node: Node<'_, '_>,
        text: &str,
        attr: &str,
    ) -> Result<[f64; N], ModelError> {
        let values = self.float_list(node, text, attr)?;
        values.try_into().map_err(|v: Vec<f64>| {
            self.error(node, format!("{attr} needs {N} number(s), got {}", v.len()))
        })
    }

    fn scalar(
        &self,
        node: Node<'_, '_>,
        text: Option<&str>,
        attr: &str,
    ) -> Result<Option<f64>, ModelError> {
        text.map(|t| self.floats::<1>(node, t, attr).map(|[v]| v)).transpose()
    }

    fn vector3(
        &self,
        node: Node<'_, '_>,
        text: Option<&str>,
        attr: &str,
    ) -> Result<Option<Vector3<f64>>, ModelError> {
        text.map(|t| self.floats::<3>(node, t, attr).map(Vector3::from)).transpose()
    }

    fn quaternion(
        &self,
        node: Node<'_, '_>,
        text: Option<&str>,
    ) -> Result<UnitQuaternion<f64>, ModelError> {
        let Some(text) = text else { return Ok(UnitQuaternion::identity()) };
        let [w, x, y, z] = self.floats::<4>(node, text, "quat")?;
        let q = Quaternion::new(w, x, y, z);
        if q.norm() < 1e-9 {
            return Err(self.error(node, "quat has zero length"));
        }
        Ok(UnitQuaternion::from_quaternion(q))
    }
}

fn elements<'a, 'input>(node: Node<'a, 'input>) -> impl Iterator<Item = Node<'a, 'input>> {
    node.children().filter(Node::is_element)
}
